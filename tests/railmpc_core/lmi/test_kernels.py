"""The compiled IPM kernels against numpy/scipy's own routines on random blocks (the reference)."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.lmi import kernels


def _tridiagonal_matrix(diag: np.ndarray, off: np.ndarray) -> np.ndarray:
    return np.diag(diag) + np.diag(off[: len(diag) - 1], 1) + np.diag(off[: len(diag) - 1], -1)


@pytest.mark.parametrize("n", [1, 2, 3, 12, 28])
def test_the_smallest_eigenvalue_below_a_bound_is_numpys_or_the_bound(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(20):
        diag, off = rng.standard_normal(n), rng.standard_normal(max(n - 1, 1))
        ref = float(np.linalg.eigvalsh(_tridiagonal_matrix(diag, off))[0])
        assert kernels._smallest_eig_below(diag, off, np.inf, 0.0) == pytest.approx(ref, rel=1e-12, abs=1e-14)
        assert kernels._smallest_eig_below(diag, off, ref + 0.5, 1e-10) == pytest.approx(ref, rel=2e-10, abs=1e-10)
        assert kernels._smallest_eig_below(diag, off, ref - 0.5, 1e-10) == ref - 0.5  # none below: the bound


@pytest.mark.parametrize("n", [1, 2, 3, 12, 28])
def test_the_tridiagonal_form_has_the_eigenvalues_of_the_lower_triangle(n: int) -> None:
    """Reference: numpy's eigvalsh of the symmetric matrix; the upper triangle holds noise and is not read."""
    rng = np.random.default_rng(10 + n)
    for _ in range(10):
        a = rng.standard_normal((n, n))
        sym = np.tril(a) + np.tril(a, -1).T
        noisy = np.tril(a) + np.triu(rng.standard_normal((n, n)), 1)
        diag, off = np.empty(n), np.empty(max(n - 1, 1))
        kernels._tridiagonal(noisy, diag, off)
        got = np.linalg.eigvalsh(_tridiagonal_matrix(diag, off))
        np.testing.assert_allclose(got, np.linalg.eigvalsh(sym), rtol=1e-12, atol=1e-12 * n)


def test_the_symmetric_operator_and_adjoint_equal_the_dense_ones() -> None:
    """Reference: the dense F of LmiProblem (m x N) times the flat buffers; blocks of two sizes, one padded."""
    from railmpc_core.lmi.ipm import LmiBlock, LmiProblem

    rng = np.random.default_rng(4)
    m, blocks = 6, []
    for n in (3, 5, 4):
        f = rng.standard_normal((m, n, n)) * (rng.random((m, n, n)) < 0.5)
        blocks.append(LmiBlock(np.eye(n), f + f.transpose(0, 2, 1)))
    problem = LmiProblem(rng.standard_normal(m), blocks)
    d = problem.step_data
    g, v = rng.standard_normal(problem.N), rng.standard_normal(m)  # g: no symmetry
    adj, op = np.empty(m), np.empty(problem.N)
    kernels.sym_adjoint(d.fd, g, adj)
    kernels.sym_operator(d.fdt, v, op)
    np.testing.assert_allclose(adj, problem.fd @ g, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(op, problem.fd.T @ v, rtol=1e-12, atol=1e-12)


def test_physical_gain_equals_the_formulations_numpy_conversion(unconstrained_solver) -> None:
    """Reference: LmiFormulation.physical (numpy's solve); Qh not positive definite is refused."""
    form = unconstrained_solver.formulation
    rng = np.random.default_rng(3)
    a = rng.standard_normal((form.n, form.n))
    qh, yh = a @ a.T + 0.1 * np.eye(form.n), rng.standard_normal((form.nu, form.n))
    v = form.v_from(1.0, qh, yh)
    s = form.scaling
    q, f, ok = kernels.physical_gain(v, form.qfull, form.nu, s.sx, s.su, form.model.dt * s.kappa)
    _, q_ref, _, f_ref = form.physical(*form.unpack(v))
    assert ok
    np.testing.assert_allclose(q, q_ref, rtol=1e-12)
    np.testing.assert_allclose(f, f_ref, rtol=1e-9, atol=1e-12 * np.abs(f_ref).max())
    assert not kernels.physical_gain(form.v_from(1.0, -qh, yh), form.qfull, form.nu, s.sx, s.su, 1.0)[2]
