"""RMSE, PCC and J on analytic cases."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import metrics


def signals(n=2000):
    t = np.linspace(0, 10, n)
    ref = np.stack([np.sin(t), np.cos(0.7 * t), 9.81 + 0.3 * np.sin(2 * t), 0.1 * np.sin(t), 0.05 * np.cos(t), 0.2 * np.sin(0.3 * t)], axis=1)
    return t, ref


@pytest.mark.parametrize("xp", [np, jnp])
def test_perfect_match_is_minus_six(xp):
    _, ref = signals()
    assert float(metrics.objective(xp.asarray(ref), xp.asarray(ref), xp)) == pytest.approx(-6.0, abs=1e-9)


def test_constant_offset_costs_its_size_in_j_units():
    _, ref = signals()
    offset = np.array([0.5, -0.2, 0.1, np.radians(2.0), 0.0, np.radians(-1.0)])
    rmse, pcc = metrics.objective_terms(ref, ref + offset)
    np.testing.assert_allclose(rmse, np.abs(offset) * [1, 1, 1, 180 / np.pi, 180 / np.pi, 180 / np.pi], atol=1e-9)
    np.testing.assert_allclose(pcc, 1.0, atol=1e-12)
    assert metrics.objective(ref, ref + offset) == pytest.approx(0.5 + 0.2 + 0.1 + 0.1 * 2.0 + 0.1 * 1.0 - 6.0)


def test_inverted_signal_has_pcc_minus_one_and_scaled_signal_pcc_one():
    _, ref = signals()
    mean = ref.mean(axis=0)
    np.testing.assert_allclose(metrics.pcc(ref, 2 * mean - ref), -1.0, atol=1e-12)
    np.testing.assert_allclose(metrics.pcc(ref, 0.3 * ref + 1.0), 1.0, atol=1e-12)


def test_flat_channels():
    ref = np.zeros((100, 6))
    ref[:, 0] = np.sin(np.arange(100))
    felt = np.zeros((100, 6))
    pcc = metrics.pcc(ref, felt)
    assert pcc[0] == 0.0  # the reference moves, the platform does not
    np.testing.assert_allclose(pcc[1:], 1.0)  # both flat and equal
    assert metrics.rmse(ref, felt)[0] == pytest.approx(np.sqrt(np.mean(np.sin(np.arange(100)) ** 2)))
    drift = felt + 1e-8 * np.sin(np.arange(100))[:, None]  # numerical drift of a platform holding still: no shape
    np.testing.assert_array_equal(metrics.pcc(ref, drift), metrics.pcc(ref, felt))
    faint = felt + 1e-4 * np.sin(np.arange(100))[:, None]  # a faint motion is still a shape (PCC is blind to scale)
    assert metrics.pcc(ref, faint)[0] == pytest.approx(1.0)


def test_batched_over_drives():
    _, ref = signals()
    batch = np.stack([ref, ref + 0.1])
    j = metrics.objective(batch, np.stack([ref, ref]))
    assert j.shape == (2,) and j[0] == pytest.approx(-6.0) and j[1] > -6.0
