"""Physical and timing constants, one home each."""

GRAVITY_M_S2 = 9.81
"""Standard gravity, m/s^2: the world frame W has gravity (0, 0, -GRAVITY_M_S2); at rest the driver
feels the specific force (0, 0, +GRAVITY_M_S2) in the cockpit and vehicle frames."""

DT_S = 0.012
"""The MCA's control period, s: one policy step, one reference sample, one robot command (83.3 Hz)."""
