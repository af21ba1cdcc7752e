"""Forward kinematics, Jacobian and IK against published vectors, roboticstoolbox and finite differences."""

import dataclasses
from math import pi

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_joints

from jaxmca import kinematics as K
from jaxmca import so3
from jaxmca.robot import DEG, FLANGE_IN_DH6_ROT


def rtb_kr500():
    rtb = pytest.importorskip("roboticstoolbox")
    from spatialmath import SE3

    links = [
        rtb.RevoluteDH(a=0.5, alpha=-pi / 2, d=1.045, flip=True),
        rtb.RevoluteDH(a=1.3),
        rtb.RevoluteDH(a=0.055, alpha=pi / 2, offset=pi / 2),
        rtb.RevoluteDH(alpha=-pi / 2, d=1.025, flip=True),
        rtb.RevoluteDH(alpha=pi / 2),
        rtb.RevoluteDH(d=0.29, flip=True),
    ]
    return rtb.DHRobot(links, tool=SE3.Ry(-pi / 2))


@pytest.mark.parametrize(
    "q_deg, flange_m",
    [((0, 0, 0, 0, 0, 0), (3.115, 0.0, 0.990)), ((0, -90, 90, 0, 0, 0), (1.815, 0.0, 2.290))],
)
def test_flange_matches_published_vectors(robot, q_deg, flange_m):
    pos, rot = K.flange_pose(robot, np.array(q_deg) * DEG)
    np.testing.assert_allclose(pos, flange_m, atol=1e-12)
    np.testing.assert_allclose(rot[:, 0], [1.0, 0.0, 0.0], atol=1e-12)  # flange x points forward


def test_flange_and_head_match_roboticstoolbox(robot, rng):
    reference = rtb_kr500()
    qs = random_joints(robot, rng, 1000, margin_rad=0.0)
    pos, rot = K.flange_pose(robot, qs)  # batched NumPy
    head_pos, head_rot = K.head_pose(robot, qs)
    # The IK's pose comes from the frame-by-frame chain, head_pose multiplies pairs first: the same pose.
    chain_pos, chain_rot, _ = K.head_pose_and_jacobian(robot, qs)
    np.testing.assert_allclose(chain_pos, head_pos, atol=1e-12)
    np.testing.assert_allclose(chain_rot, head_rot, atol=1e-12)
    for i, q in enumerate(qs):
        t = reference.fkine(q).A
        np.testing.assert_allclose(pos[i], t[:3, 3], atol=1e-9)
        np.testing.assert_allclose(rot[i], t[:3, :3], atol=1e-9)
        # The head is the flange composed with the constant mounting transform.
        np.testing.assert_allclose(head_pos[i], t[:3, 3] + t[:3, :3] @ robot.head_in_flange_pos_m, atol=1e-9)
        np.testing.assert_allclose(head_rot[i], t[:3, :3] @ robot.head_in_flange_rot, atol=1e-9)


def test_neutral_pose_aligns_cockpit_with_world(robot):
    _, rot = K.head_pose(robot, robot.q_neutral_rad)
    np.testing.assert_allclose(rot, np.eye(3), atol=1e-12)


def test_jacobian_matches_autodiff(robot, rng):
    def head_twist_coordinates(q, q0):
        """Head position and vee(skew part of R R0^T): at q = q0 its derivative is the angular Jacobian."""
        pos, rot = K.head_pose(robot, q, jnp)
        _, rot0 = K.head_pose(robot, q0, jnp)
        m = rot @ rot0.T
        return jnp.concatenate([pos, 0.5 * jnp.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])])

    for q in random_joints(robot, rng, 50):
        auto = jax.jacfwd(head_twist_coordinates)(jnp.asarray(q), jnp.asarray(q))
        _, _, analytic = K.head_pose_and_jacobian(robot, q)
        np.testing.assert_allclose(analytic, np.asarray(auto), atol=1e-6)


def test_jacobian_matches_finite_differences(robot, rng):
    eps = 1e-6
    for q in random_joints(robot, rng, 50):
        _, rot0, analytic = K.head_pose_and_jacobian(robot, q)
        numeric = np.zeros((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            p_plus, r_plus = K.head_pose(robot, q + dq)
            p_minus, r_minus = K.head_pose(robot, q - dq)
            numeric[:3, j] = (p_plus - p_minus) / (2 * eps)
            numeric[3:, j] = so3.log_map(r_plus @ r_minus.T, np) / (2 * eps)
        np.testing.assert_allclose(analytic, numeric, atol=1e-6)


def test_jacobian_flange_matches_roboticstoolbox(robot, rng):
    """rtb's jacob0 is the flange-point Jacobian: ours with the head moved onto the flange."""
    reference = rtb_kr500()
    at_flange = robot.replace(head_in_flange_pos_m=np.zeros(3), head_in_flange_rot=np.eye(3))
    for q in random_joints(robot, rng, 100):
        _, _, jac = K.head_pose_and_jacobian(at_flange, q)
        np.testing.assert_allclose(jac, reference.jacob0(q), atol=1e-9)


def _targets_near(robot, q, rng, dist_m, angle_rad):
    pos, rot = K.head_pose(robot, q)
    d = rng.normal(size=3)
    w = rng.normal(size=3)
    return pos + dist_m * d / np.linalg.norm(d), so3.exp_map(angle_rad * w / np.linalg.norm(w), np) @ rot


def test_dls_step_reduces_pose_error(robot, rng):
    for q in random_joints(robot, rng, 300, margin_rad=0.1):
        reachable = q + rng.uniform(-0.05, 0.05, size=6)
        target_pos, target_rot = K.head_pose(robot, reachable)
        pos, rot = K.head_pose(robot, q)
        before = np.linalg.norm(K.pose_error(target_pos, target_rot, pos, rot))
        q_next, _ = K.inverse_kinematics(robot, q, target_pos, target_rot, 1, 0.01)
        after = np.linalg.norm(K.pose_error(target_pos, target_rot, *K.head_pose(robot, q_next)))
        assert after < 0.5 * before


def test_the_weighted_dls_step_is_the_weighted_damped_least_squares_solution(robot, rng):
    """``dls_pseudo_inverse(J, d, joint_weights=w) @ e`` minimises ``|J x - e|^2 + d^2 sum(x_j^2 / w_j)``: against
    NumPy's least squares of the stacked system [J; d diag(w)^-1/2] x = [e; 0]. All weights 1 is the unweighted
    step; with the damping small it solves J x = e whatever the weights (a 6-joint arm has no joint to spare)."""
    weights = np.array([1.0, 0.5, 1.0, 0.1, 0.9, 0.6])
    for q in random_joints(robot, rng, 5):
        _, _, jac = K.head_pose_and_jacobian(robot, q)
        e = rng.normal(0.0, 0.3, 6)
        for damping in (0.05, 0.5, 2.0):
            stacked = np.vstack([jac, damping * np.diag(1.0 / np.sqrt(weights))])
            expected = np.linalg.lstsq(stacked, np.concatenate([e, np.zeros(6)]), rcond=None)[0]
            np.testing.assert_allclose(K.dls_pseudo_inverse(jac, damping, np, weights) @ e, expected, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(K.dls_pseudo_inverse(jac, damping, np, np.ones(6)), K.dls_pseudo_inverse(jac, damping), atol=1e-12)
            weighted = np.asarray(K.dls_pseudo_inverse(jnp.asarray(jac), damping, jnp, weights))
            np.testing.assert_allclose(weighted, K.dls_pseudo_inverse(jac, damping, np, weights), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(jac @ (K.dls_pseudo_inverse(jac, 1e-7, np, weights) @ e), e, atol=1e-6)


def operating_joints(robot, rng, n, spread_rad=0.3):
    """Joint vectors around the neutral pose (the platform's operating region), inside the limits."""
    lim = robot.limits
    q = robot.q_neutral_rad + rng.uniform(-spread_rad, spread_rad, size=(n, 6))
    return np.clip(q, lim.q_min_rad + 0.05, lim.q_max_rad - 0.05)


def test_ik_residual_for_per_step_targets(robot, config, rng):
    """Targets 5 mm and 0.5 deg away: after the configured iterations the residual is tiny."""
    worst_pos, worst_rot = 0.0, 0.0
    for q in operating_joints(robot, rng, 500):
        target_pos, target_rot = _targets_near(robot, q, rng, 0.005, 0.5 * DEG)
        q_ik, _ = K.inverse_kinematics(robot, q, target_pos, target_rot, config.ik_iterations, config.ik_damping)
        err = K.pose_error(target_pos, target_rot, *K.head_pose(robot, q_ik))
        worst_pos = max(worst_pos, np.linalg.norm(err[:3]))
        worst_rot = max(worst_rot, np.linalg.norm(err[3:]))
    assert worst_pos < 1e-5
    assert worst_rot < 1e-4


def test_numpy_and_jax_kinematics_agree(robot, rng):
    qs = random_joints(robot, rng, 200)
    pos_np, rot_np, jac_np = K.head_pose_and_jacobian(robot, qs, np)
    pos_j, rot_j, jac_j = jax.jit(lambda q: K.head_pose_and_jacobian(robot, q, jnp))(qs)
    np.testing.assert_allclose(pos_np, pos_j, atol=1e-12)
    np.testing.assert_allclose(rot_np, rot_j, atol=1e-12)
    np.testing.assert_allclose(jac_np, jac_j, atol=1e-12)
    pinv_np = K.dls_pseudo_inverse(jac_np, 0.01, np)
    pinv_j = K.dls_pseudo_inverse(jnp.asarray(jac_np), 0.01, jnp)
    np.testing.assert_allclose(pinv_np, pinv_j, atol=1e-9)


def test_flange_in_dh6_is_ry_minus_90():
    c, s = np.cos(-pi / 2), np.sin(-pi / 2)
    np.testing.assert_allclose(FLANGE_IN_DH6_ROT, [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-15)


def test_the_arm_is_its_own_mirror_image_with_a1_a4_a6_flipped(robot, rng):
    """Left-right symmetry in W's x-z plane: A1, A4, A6 (the axes in that plane at the neutral pose) flip,
    A2, A3, A5 keep; checked on joints anywhere in the limits, not only the samples the search used."""
    signs = K.mirror_joint_signs(robot)
    np.testing.assert_array_equal(signs, [-1, 1, 1, -1, 1, -1])
    q = random_joints(robot, rng, 50)
    pos, rot = K.head_pose(robot, q)
    mirrored_pos, mirrored_rot = K.head_pose(robot, robot.q_neutral_rad + signs * (q - robot.q_neutral_rad))
    mirror = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(mirrored_pos, pos * [1.0, -1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(mirrored_rot, mirror @ rot @ mirror, atol=1e-12)
    # an arm leaning sideways at rest, or with a one-sided A1 range, has no such mirror image
    assert K.mirror_joint_signs(robot.replace(q_neutral_rad=robot.q_neutral_rad + [0.3, 0, 0, 0, 0, 0])) is None
    one_sided = robot.limits.q_min_rad.copy()
    one_sided[0] = -100 * DEG
    assert K.mirror_joint_signs(robot.replace(limits=dataclasses.replace(robot.limits, q_min_rad=one_sided))) is None
