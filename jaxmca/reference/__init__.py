"""The reference cues an MCA reproduces: the car model (``vehicle``), the driver scenarios (``scenarios``),
the cue-log format (``cuelog``: CSV I/O and resampling; ``preprocessing``; ``plots``), the datasets
(``datasets``: generated splits and the real comma2k19 drive) and their CLI (``python -m jaxmca.reference``).

Importing this package imports no JAX; ``vehicle`` and the dataset generation do.
"""
