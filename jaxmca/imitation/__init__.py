"""Imitation: teaching the policy network from an expert controller before PPO improves it.

``nmpc_expert``: the envelope NMPC in ``hold`` mode (what a live simulator can run) as the expert of
behaviour cloning and DAgger. The feedback-washout teacher lives in ``jaxmca.warm_start``.
"""
