"""The few array operations whose fastest form differs between NumPy and XLA:CPU.

Everything else in the physics is plain array code that runs unchanged under ``numpy`` and
``jax.numpy``. These helpers compute the same mathematics both ways:

- XLA:CPU lowers small batched ``dot_general`` (4x4 products over thousands of envs) to a slow
  per-matrix loop; a broadcast multiply and sum fuses into one vectorised loop (about 50x faster
  measured on the 2-core CI machine). NumPy, in contrast, pays per call, so one ``dot`` or ``@`` is
  fastest there.
- A batched ``linalg.solve`` is a LAPACK call per env under XLA:CPU; an unrolled Cholesky of the
  small SPD system is elementwise and fuses. NumPy's LAPACK solve is one call.
- NumPy's per-call overhead dominates on 3- to 16-element arrays: ``dot`` beats ``matmul`` and a
  product with ones beats a reduction.
- ``np.stack`` costs about 3 us for a few tiny arrays or scalars; ``np.array`` of the list does the same
  in about 1 us.

``tests/test_arrays.py`` checks that both forms agree.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from numpy.linalg._umath_linalg import solve as _lapack_solve


def stack(items, axis, xp):
    """``xp.stack(items, axis)``; for NumPy through ``np.array``, about 3x faster on tiny arrays."""
    if xp is not np:
        return xp.stack(items, axis=axis)
    out = np.array(items)
    target = axis % out.ndim
    return out if target == 0 else np.moveaxis(out, 0, target)


def matmul(a, b, xp):
    """Matrix product over the last two axes, broadcasting the leading ones; ``a`` may be a vector
    (..., k) when ``b`` is one matrix (k, m).

    NumPy: ``dot`` for a single matrix ``b`` (the same product, without matmul's per-call overhead:
    about 2.5x faster on 4x4). JAX: a broadcast multiply and sum, which fuses with its neighbours
    (a GEMM, even by a constant, is a kernel of its own on XLA:CPU).
    """
    if xp is np:
        return a.dot(b) if b.ndim == 2 else a @ b
    if a.ndim == b.ndim - 1:  # a vector times a matrix
        return (a[..., :, None] * b).sum(axis=-2)
    return (a[..., :, :, None] * b[..., None, :, :]).sum(axis=-2)


def matvec(a, v, xp):
    """Matrix-vector product ``a @ v`` over the last axes, broadcasting the leading ones."""
    if xp is np:
        return a.dot(v) if a.ndim == 2 and v.ndim == 1 else (a @ v[..., None])[..., 0]
    return (a * v[..., None, :]).sum(axis=-1)


def sum_squares(v, xp):
    """``(v * v).sum(axis=-1, keepdims=True)`` for v (..., n), as a product with a column of ones:
    NumPy's reductions cost about 2 us more per call than a ``dot`` on tiny arrays."""
    return matmul(v * v, _ones_column(v.shape[-1]), xp)


@functools.cache
def _ones_column(n: int) -> np.ndarray:
    return np.ones((n, 1))


def solve_spd(a, b, xp):
    """Solve ``a x = b`` for a symmetric positive-definite ``a`` (..., n, n) and b (..., n, k).

    NumPy: the LAPACK gufunc behind ``np.linalg.solve``, called directly. The wrapper's argument
    checks and its ``errstate`` context cost several times the 6x6 solve itself (and slow the ufunc
    calls after it); its one service, raising on a singular matrix, cannot arise for an SPD ``a``.
    ``tests/test_arrays.py`` checks the two agree.
    """
    if xp is np:
        return _lapack_solve(a, b, signature="dd->d")
    return _cholesky_solve_unrolled(a, b, xp)


def _cholesky_solve_unrolled(a, b, xp):
    """Cholesky factorisation and two triangular solves, unrolled into elementwise operations."""
    n = a.shape[-1]
    lower = [[None] * n for _ in range(n)]
    for j in range(n):
        diag = a[..., j, j] - sum(lower[j][k] * lower[j][k] for k in range(j))
        lower[j][j] = xp.sqrt(diag)
        for i in range(j + 1, n):
            off = a[..., i, j] - sum(lower[i][k] * lower[j][k] for k in range(j))
            lower[i][j] = off / lower[j][j]
    y = []
    for i in range(n):
        y.append((b[..., i, :] - sum(lower[i][k][..., None] * y[k] for k in range(i))) / lower[i][i][..., None])
    x = [None] * n
    for i in reversed(range(n)):
        rest = sum(lower[k][i][..., None] * x[k] for k in range(i + 1, n))
        x[i] = (y[i] - rest) / lower[i][i][..., None]
    return xp.stack(x, axis=-2)


def scan(step, carry, xs, xp):
    """``step(carry, x) -> (carry, y)`` over the leading axis of ``xs``; returns (carry, stacked y).
    JAX: ``lax.scan`` (one loop in the compiled program); NumPy: a Python loop."""
    if xp is not np:
        import jax

        return jax.lax.scan(step, carry, xs)
    ys = []
    for x in xs:
        carry, y = step(carry, x)
        ys.append(y)
    return carry, np.stack(ys)


# Control flow that NumPy evaluates lazily (only the branch taken, as Python's ``and``, ``or`` and ``if``)
# and that traced code (jax.numpy) evaluates in full and selects from. Conditions are thunks.


def all_of(xp, *conditions):
    """``c1() and c2() and ...``; NumPy stops at the first false one."""
    if xp is np:
        return all(bool(c()) for c in conditions)
    out = conditions[0]()
    for c in conditions[1:]:
        out = xp.logical_and(out, c())
    return out


def any_of(xp, *conditions):
    """``c1() or c2() or ...``; NumPy stops at the first true one."""
    if xp is np:
        return any(bool(c()) for c in conditions)
    out = conditions[0]()
    for c in conditions[1:]:
        out = xp.logical_or(out, c())
    return out


def choose(pred, if_true, if_false, xp):
    """``if_true() if pred else if_false()`` for a scalar ``pred``; the results may be arrays, or tuples or
    dataclasses of them (traced: ``jax.lax.cond``, which ``jaxmca.codegen`` compiles to an ``if``)."""
    if xp is np:
        return if_true() if bool(pred) else if_false()
    import jax

    rebuilders = []

    def flat(branch):
        def run():
            leaves, rebuild = _flatten(branch())
            rebuilders.append(rebuild)
            return tuple(leaves)
        return run

    leaves = jax.lax.cond(pred, flat(if_true), flat(if_false))
    return rebuilders[0](leaves)


def _flatten(value):
    """(leaves, rebuild) of an array, or a tuple or dataclass of them (a pytree without registering one)."""
    if isinstance(value, tuple) or dataclasses.is_dataclass(value):
        names = [f.name for f in dataclasses.fields(value)] if dataclasses.is_dataclass(value) else None
        parts = [_flatten(v) for v in (value if names is None else (getattr(value, n) for n in names))]
        sizes = [len(leaves) for leaves, _ in parts]

        def rebuild(leaves):
            items, start = [], 0
            for (_, inner), size in zip(parts, sizes):
                items.append(inner(leaves[start:start + size]))
                start += size
            return tuple(items) if names is None else dataclasses.replace(value, **dict(zip(names, items)))

        return [leaf for leaves, _ in parts for leaf in leaves], rebuild
    return [value], lambda leaves: leaves[0]


def once(thunk):
    """``thunk`` evaluated at its first call only (a value two lazy conditions share)."""
    cache = []

    def value():
        if not cache:
            cache.append(thunk())
        return cache[0]

    return value
