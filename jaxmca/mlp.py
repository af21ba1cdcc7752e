"""The policy network's forward pass, for numpy (deployment) and jax.numpy (training, tests).

A network is a list of dense layers ``(kernel (n_in, n_out), bias (n_out,))``; the activation follows
every layer but the last.
"""

from __future__ import annotations

import numpy as np

ACTIVATIONS = ("tanh", "relu", "swish")


def activation(name: str, xp=np):
    """The activation ``name`` (one of ``ACTIVATIONS``) as a function of ``xp`` arrays."""
    if name == "tanh":
        return xp.tanh
    if name == "relu":
        return lambda x: xp.maximum(x, 0.0)
    if name == "swish":  # x * sigmoid(x), as flax.linen.swish
        return lambda x: x / (1.0 + xp.exp(-x))
    raise ValueError(f"activation {name!r}: choose one of {', '.join(ACTIVATIONS)}")


def forward(layers, activation_name: str, x, xp=np):
    """The network's output for inputs ``x`` (..., n_in)."""
    act = activation(activation_name, xp)
    for i, (kernel, bias) in enumerate(layers):
        x = x @ kernel + bias
        if i < len(layers) - 1:
            x = act(x)
    return x
