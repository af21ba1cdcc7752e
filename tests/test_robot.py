"""The robot as data: validation with clear messages, the KR 500 defaults, pytree behaviour."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import jax_backend as jb
from jaxmca.robot import DEG, KUKA_KR600, MPI_CMS, JointLimits, kr500


def test_kr500_defaults_are_the_reference_values():
    robot = kr500()
    np.testing.assert_allclose(robot.dh_a_m, [0.5, 1.3, 0.055, 0, 0, 0])
    np.testing.assert_allclose(robot.dh_d_m, [1.045, 0, 0, 1.025, 0, 0.29])
    np.testing.assert_allclose(robot.limits.qdd_max_rad_s2 / DEG, [96.0, 68.6, 125.4, 32.3, 93.1, 75.5])
    np.testing.assert_allclose(robot.limits.qd_max_rad_s / DEG, [67.6, 55.9, 67.6, 74.5, 74.5, 117.6])
    np.testing.assert_allclose(robot.q_neutral_rad / DEG, [0, -90, 65, 0, 25, 0])
    assert kr500(KUKA_KR600).limits.q_max_rad[2] == pytest.approx(144 * DEG)


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(dh_a_m=[0.5, 1.3]), "'dh_a_m': expected shape (6,)"),
        (dict(dh_d_m=[np.nan] * 6), "'dh_d_m': contains NaN"),
        (dict(joint_sign=[1, 1, 1, 1, 1, 0.5]), "'joint_sign'"),
        (dict(head_in_flange_rot=np.diag([1.0, 1.0, -1.0])), "'head_in_flange_rot'"),
        (dict(q_neutral_rad=np.zeros(6)), "'q_neutral_rad'"),
    ],
)
def test_bad_robot_fields_are_rejected_by_name(change, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        kr500().replace(**change).checked()


def test_bad_limits_are_rejected():
    with pytest.raises(ValueError, match="q_min_rad must be below q_max_rad"):
        JointLimits.from_degrees([0] * 6, [-1] * 6, [1] * 6, [1] * 6)
    with pytest.raises(ValueError, match="must be positive"):
        JointLimits.from_degrees([-1] * 6, [1] * 6, [0] * 6, [1] * 6)
    with pytest.raises(ValueError, match="'qd_max_rad_s': expected shape"):
        JointLimits(MPI_CMS.q_min_rad, MPI_CMS.q_max_rad, np.ones(5), MPI_CMS.qdd_max_rad_s2).checked()


def test_robot_is_a_pytree_that_jit_and_vmap_accept():
    robot = kr500()
    leaves = jax.tree_util.tree_leaves(robot)
    assert len(leaves) == 12  # 5 DH arrays, 4 limits, 2 head-mount arrays, the neutral pose
    pos = jax.jit(lambda r: jb.head_pose(r, r.q_neutral_rad)[0])(robot)
    # vmap over robot variants: head mounts 0.1 m apart move the head point accordingly.
    offsets = jnp.array([[0.8, 0.0, 0.5], [0.9, 0.0, 0.5]])
    variants = jax.vmap(lambda p: robot.replace(head_in_flange_pos_m=p))(offsets)
    heads = jax.vmap(lambda r: jb.head_pose(r, r.q_neutral_rad)[0])(variants)
    np.testing.assert_allclose(heads[0], pos, atol=1e-12)
    np.testing.assert_allclose(heads[1] - heads[0], [0.1, 0.0, 0.0], atol=1e-12)
