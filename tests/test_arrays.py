"""The backend-specific helpers compute the same mathematics under NumPy and JAX."""

import jax.numpy as jnp
import numpy as np

from jaxmca import arrays, so3


def test_matmul_matvec_agree(rng):
    a, b, v = rng.normal(size=(5, 6, 4, 4)), rng.normal(size=(5, 6, 4, 4)), rng.normal(size=(5, 6, 4))
    np.testing.assert_allclose(arrays.matmul(a, b, jnp), arrays.matmul(a, b, np), atol=1e-12)
    np.testing.assert_allclose(arrays.matvec(a, v, jnp), arrays.matvec(a, v, np), atol=1e-12)
    np.testing.assert_allclose(arrays.matvec(a[0, 0], v[0, 0], np), a[0, 0] @ v[0, 0], atol=1e-12)


def test_products_with_a_single_matrix_agree(rng):
    """A vector or a batch times one matrix: NumPy's ``dot`` path and the broadcast path of JAX."""
    m = rng.normal(size=(6, 12))
    for a in (rng.normal(size=6), rng.normal(size=(5, 6)), rng.normal(size=(4, 5, 6))):
        np.testing.assert_allclose(arrays.matmul(a, m, np), a @ m, atol=1e-12)
        np.testing.assert_allclose(arrays.matmul(jnp.asarray(a), jnp.asarray(m), jnp), a @ m, atol=1e-12)
    v = rng.normal(size=(5, 3))
    np.testing.assert_allclose(arrays.sum_squares(v, np), (v * v).sum(axis=-1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(arrays.sum_squares(jnp.asarray(v), jnp), (v * v).sum(axis=-1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(arrays.sum_squares(v[0], np), [(v[0] * v[0]).sum()], atol=1e-12)


def test_spd_solvers_agree(rng):
    m = rng.normal(size=(7, 6, 6))
    a = m @ np.swapaxes(m, -1, -2) + 0.1 * np.eye(6)
    b = rng.normal(size=(7, 6, 3))
    x_np = arrays.solve_spd(a, b, np)
    np.testing.assert_allclose(a @ x_np, b, atol=1e-9)
    np.testing.assert_allclose(x_np, np.linalg.solve(a, b), atol=1e-12)  # the gufunc without its wrapper
    np.testing.assert_allclose(arrays.solve_spd(a[0], b[0], np), np.linalg.solve(a[0], b[0]), atol=1e-12)
    np.testing.assert_allclose(arrays.solve_spd(jnp.asarray(a), jnp.asarray(b), jnp), x_np, atol=1e-9)


def test_rotation_helpers_against_scipy(rng):
    from scipy.spatial.transform import Rotation

    w = rng.normal(size=(200, 3)) * rng.uniform(0, 3.0, size=(200, 1))
    w[:3] = [[0, 0, 0], [1e-9, 0, 0], [0, -1e-6, 2e-6]]
    ref = Rotation.from_rotvec(w)
    for xp in (np, jnp):
        np.testing.assert_allclose(so3.exp_map(xp.asarray(w), xp), ref.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(so3.log_map(xp.asarray(ref.as_matrix()), xp), ref.as_rotvec(), atol=1e-9)
        roll_pitch_yaw = ref.as_euler("ZYX")[:, ::-1]
        np.testing.assert_allclose(so3.euler_zyx(xp.asarray(ref.as_matrix()), xp), roll_pitch_yaw, atol=1e-9)
        a, b = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
        np.testing.assert_allclose(so3.cross(xp.asarray(a), xp.asarray(b), xp), np.cross(a, b), atol=1e-12)
        np.testing.assert_allclose(so3.skew(xp.asarray(a), xp) @ b[..., None], np.cross(a, b)[..., None], atol=1e-12)


def test_matvec_broadcasts_a_single_matrix_over_vectors(rng):
    a, v = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))  # three vectors, not a matrix
    expected = v @ a.T
    np.testing.assert_allclose(arrays.matvec(a, v, np), expected, atol=1e-12)
    np.testing.assert_allclose(arrays.matvec(a, v, jnp), expected, atol=1e-12)
