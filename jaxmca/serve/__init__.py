"""The MCA on the wire: ``python -m jaxmca.serve`` (a UDP server between a vehicle simulation and the
robot) and ``python -m jaxmca.serve.replay`` (a client that plays a cue log to it). The protocol is
``jaxmca.serve.protocol``; the logic ``jaxmca.serve.server``."""
