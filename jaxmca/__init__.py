"""jaxmca: deep-reinforcement-learning motion cueing for serial-robot motion simulators.

Importing the package imports no JAX: the NumPy deployment path (``robot``, ``kinematics``,
``platform``) runs without it; ``jaxmca.jax_backend`` binds the same code to ``jax.numpy``.
"""

__version__ = "0.1.0"
