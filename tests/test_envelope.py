"""The cockpit envelope against hand-computed cases, in NumPy and JAX."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import envelope as E
from jaxmca.so3 import rot_zyx

ENV = E.CockpitEnvelope()
ORIGIN, ROT0 = np.array([2.5, 0.0, 3.2]), np.eye(3)
UPRIGHT = np.array([0.0, 0.0, 9.81])


def margin_of(roll_deg=0.0, pitch_deg=0.0, yaw_deg=0.0, offset=(0.0, 0.0, 0.0), f=UPRIGHT, xp=np):
    rot = rot_zyx(np.radians([roll_deg, pitch_deg, yaw_deg]), np)
    return E.margin(ENV, ORIGIN, ROT0, ORIGIN + np.asarray(offset), xp.asarray(rot), xp.asarray(f), xp)


@pytest.mark.parametrize("case, expected", [
    (dict(), 1.0),                                       # neutral, at rest
    (dict(roll_deg=40.0), (30 - 40) / 30),               # rolled past the 30 deg bound
    (dict(pitch_deg=-15.0, offset=(0.5, 0, 0)), 0.5),    # tilt 15/30 left, head 0.5 of 1 m left
    (dict(yaw_deg=45.0), 0.0),                           # on the yaw edge
    (dict(offset=(0, 0, -0.9)), (0.6 - 0.9) / 0.6),      # the head 0.9 m down: out of the box
    (dict(f=(0.0, 0.0, 2.0)), (2.0 - 4.0) / (9.81 - 4.0)),  # lifted out of the seat
    (dict(roll_deg=180.0), (30 - 180) / 30),             # upside down
])
def test_margin_by_hand(case, expected):
    assert float(margin_of(**case)) == pytest.approx(expected, abs=1e-9)
    assert float(margin_of(**case, xp=jnp)) == pytest.approx(expected, abs=1e-6)


def test_margins_name_each_bound_and_batch():
    rots = np.stack([rot_zyx(np.radians([r, 0.0, 0.0]), np) for r in (0.0, 10.0, 50.0)])
    m = E.margins(ENV, ORIGIN, ROT0, np.tile(ORIGIN, (3, 1)), rots, np.tile(UPRIGHT, (3, 1)))
    assert m.shape == (3, len(E.MARGIN_NAMES))
    np.testing.assert_allclose(m[:, E.MARGIN_NAMES.index("roll")], np.radians([30.0, 20.0, -20.0]), atol=1e-12)
    np.testing.assert_allclose(m[:, E.MARGIN_NAMES.index("f_z")], 9.81 - 4.0)
    assert E.CockpitEnvelope.from_dict(ENV.to_dict()) == ENV


def test_pose_margin_leaves_out_the_force_and_pose_distance_is_in_units_of_the_bounds():
    rolled, turned = (rot_zyx(np.radians(a), np) for a in ([12.0, 0.0, 0.0], [0.0, 0.0, -9.0]))
    assert float(E.pose_margin(ENV, ORIGIN, ROT0, ORIGIN, rolled)) == pytest.approx(18 / 30, abs=1e-9)
    assert float(margin_of(roll_deg=12.0, f=(0.0, 0.0, 5.0))) < 0.2  # the force bound, which pose_margin leaves out
    assert float(E.pose_distance(ENV, ORIGIN, ROT0, ORIGIN, rolled, ORIGIN, ROT0)) == pytest.approx(12 / 30, abs=1e-9)
    # the larger of 9/45 (yaw) and 0.3/0.6 (the head 0.3 m lower): 0.5
    d = E.pose_distance(ENV, ORIGIN, ROT0, ORIGIN, turned, ORIGIN + np.array([0.0, 0.0, -0.3]), ROT0, jnp)
    assert float(d) == pytest.approx(0.5, abs=1e-6)
