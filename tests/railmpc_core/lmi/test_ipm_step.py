"""The compiled IPM iteration (railmpc_core.lmi.ipm_step): its parts against numpy's own routines, and one
iteration on the LMI-MPC problem keeps what a Newton step of the method must keep."""

from __future__ import annotations

import numpy as np
import pytest
from railmpc_core.lmi.config import LmiConfig
from railmpc_core.lmi.ipm import LmiProblem, _Iterate
from railmpc_core.lmi.ipm_step import inverse_factors, step_length
from railmpc_core.lmi.solver import LmiMpcSolver


def _flat_spd(rng: np.random.Generator, sizes: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Blocks of the given sizes as one flat buffer: (buffer, offsets, sizes, the blocks)."""
    blocks = []
    for n in sizes:
        a = rng.standard_normal((n, n))
        blocks.append(a @ a.T + n * np.eye(n))
    boff = np.cumsum([0] + [n * n for n in sizes[:-1]]).astype(np.intp)
    return np.concatenate([b.ravel() for b in blocks]), boff, np.array(sizes, dtype=np.intp), blocks


def test_inverse_factors_are_the_inverse_cholesky_factors_and_w_is_s_inverse() -> None:
    rng = np.random.default_rng(1)
    s, boff, bn, sb = _flat_spd(rng, [12, 28, 3])
    z, _, _, zb = _flat_spd(rng, [12, 28, 3])
    cs, cz, w = np.empty_like(s), np.empty_like(s), np.empty_like(s)
    assert inverse_factors(s, z, boff, bn, cs, cz, w)
    for o, n, x, y in zip(boff, bn, sb, zb, strict=True):
        block = slice(o, o + n * n)
        np.testing.assert_allclose(cs[block].reshape(n, n), np.linalg.inv(np.linalg.cholesky(x)), atol=1e-12)
        np.testing.assert_allclose(cz[block].reshape(n, n), np.linalg.inv(np.linalg.cholesky(y)), atol=1e-12)
        np.testing.assert_allclose(w[block].reshape(n, n), np.linalg.inv(x), rtol=1e-9, atol=1e-13)


def test_a_block_that_is_not_positive_definite_is_reported() -> None:
    z = np.concatenate([np.eye(2).ravel(), np.eye(3).ravel()])
    s = np.concatenate([np.eye(2).ravel(), np.diag([1.0, -1.0, 1.0]).ravel()])
    boff, bn = np.array([0, 4], dtype=np.intp), np.array([2, 3], dtype=np.intp)
    out = [np.empty_like(s) for _ in range(3)]
    assert inverse_factors(z, z, boff, bn, *out)
    assert not inverse_factors(s, z, boff, bn, *out)
    assert not inverse_factors(z, s, boff, bn, *out)


def _numpy_step_length(xs: list[np.ndarray], ds: list[np.ndarray], fraction: float) -> float:
    """min(1, fraction / -lambda_min) over the blocks (or stacks of blocks) x, d, lambda_min of L^-1 d L^-T with
    x = L L', by numpy's Cholesky and eigenvalues (the reference for the compiled step length)."""
    lam = min(float(np.linalg.eigvalsh(np.linalg.solve(np.linalg.cholesky(x), np.swapaxes(np.linalg.solve(
        np.linalg.cholesky(x), d), -1, -2))).min()) for x, d in zip(xs, ds, strict=True))
    return 1.0 if lam >= -fraction else fraction / -lam


@pytest.mark.parametrize("scale", [0.1, 1.0, 10.0])
def test_the_step_length_keeps_every_block_positive_definite_by_the_fraction(scale: float) -> None:
    rng = np.random.default_rng(int(scale * 10))
    for _ in range(10):
        s, boff, bn, sb = _flat_spd(rng, [12, 28, 12])
        d = np.concatenate([scale * (lambda a: a + a.T)(rng.standard_normal((n, n))).ravel() for n in bn])
        cs, cz, w = np.empty_like(s), np.empty_like(s), np.empty_like(s)
        assert inverse_factors(s, s, boff, bn, cs, cz, w)
        expected = _numpy_step_length(sb, [d[o:o + n * n].reshape(n, n) for o, n in zip(boff, bn, strict=True)], 0.95)
        assert step_length(s, cs, d, boff, bn, 0.95) == pytest.approx(expected, rel=1e-9)


@pytest.fixture(scope="module")
def solver(model, w_variance) -> LmiMpcSolver:
    return LmiMpcSolver(model, LmiConfig(u_max=60e3, defl_max=0.06), w_variance=w_variance)


@pytest.fixture(scope="module")
def problem(solver, state_cov) -> LmiProblem:
    be = solver.backend()
    x0 = 1.5 * np.linalg.cholesky(state_cov) @ np.random.default_rng(0).standard_normal(10)
    be.problem.set_f0(0, solver.formulation.f0_blocks_for(x0)[0])
    return be.problem


def test_one_iteration_scales_both_residuals_by_one_minus_the_step_and_keeps_s_z_positive(problem: LmiProblem) -> None:
    """The Newton equations of the step: dS = rp + A(dv) and A*(dZ) = rd, so after a step of a_p, a_d the primal
    residual F(v) - S is (1 - a_p) rp and the dual residual q - A*(Z) is (1 - a_d) rd (to the Schur solve)."""
    it = _Iterate(problem, np.zeros(problem.m), np.stack([3.0 * problem.eye, 3.0 * problem.eye]))
    for k in range(8):
        rp, rd = it.rp.copy(), it.rd.copy()
        assert it.step(it.progress().mu, 0.95, first=k == 0)
        ap, ad = it.info[0], it.info[1]
        assert 0 < ap <= 1 and 0 < ad <= 1
        it.recompute_residuals()
        np.testing.assert_allclose(it.rp, (1 - ap) * rp, atol=1e-9 * (1 + np.abs(rp).max()))
        np.testing.assert_allclose(it.rd, (1 - ad) * rd, atol=1e-7 * (1 + np.abs(rd).max()))
        for flat in (it.s, it.z):
            for g in problem.groups:
                assert np.linalg.eigvalsh(flat[g.sl].reshape(g.shape1)).min() > 0


def test_the_centring_weight_stays_in_0_1_when_the_last_step_lengths_overshoot(solver, problem: LmiProblem,
                                                                               state_cov) -> None:
    """Mehrotra's sigma = (mu_aff / mu)^3 from the previous step lengths: at a new state those can be too long for
    the predictor direction (S + dS, Z + dZ indefinite, <S + dS, Z + dZ> < 0); mu_aff is then 0, not negative."""
    f17 = problem.f0[problem.layout[0, 0]:problem.layout[0, 0] + problem.layout[0, 1] ** 2].copy()
    r = problem.solve(tol=1e-6, max_iter=50, warm_mu=1e-6)  # a near-optimal iterate at the fixture's state
    assert r.warm is not None
    rng = np.random.default_rng(3)
    sigmas = []
    try:
        for _ in range(5):
            x = 2.0 * np.linalg.cholesky(state_cov) @ rng.standard_normal(10)  # another state: (17h) moves
            problem.set_f0(0, solver.formulation.f0_blocks_for(x)[0])
            it = _Iterate(problem, r.warm.v.copy(), np.stack([r.warm.S, r.warm.Z]))
            it.steps[:] = 1.0
            assert it.step(it.progress().mu, 0.95, first=False)
            sigmas.append(float(it.info[4]))
    finally:
        n = problem.layout[0, 1]
        problem.set_f0(0, f17.reshape(n, n)[:problem.layout[0, 2], :problem.layout[0, 2]])
    assert min(sigmas) >= 0.0 and max(sigmas) <= 1.0, sigmas


def _numpy_iteration(problem: LmiProblem, v, s, z, rp, rd, mu: float, fraction: float = 0.95):
    """The HKM predictor-corrector iteration of railmpc_core.lmi.ipm's module docstring written out in numpy on
    the dense Schur formula (the reference): returns the new v, S, Z and the step lengths."""
    def blockwise(f, *flats):
        out = np.empty(problem.N)
        for g in problem.groups:
            out[g.sl] = f(*(x[g.sl].reshape(g.shape1) for x in flats)).ravel()
        return out

    def sym(flat):
        return blockwise(lambda a: 0.5 * (a + a.transpose(0, 2, 1)), flat)

    def step(x, d):  # fraction of the largest step keeping x + step d positive definite, at most 1
        return _numpy_step_length([x[g.sl].reshape(g.shape1) for g in problem.groups],
                                  [d[g.sl].reshape(g.shape1) for g in problem.groups], fraction)

    fd, w = problem.fd, blockwise(np.linalg.inv, s)
    schur = problem.schur_dense(np.stack([w, z]))
    zrw = fd @ blockwise(lambda a, b, c: a @ b @ c, z, rp, w)
    dv = np.linalg.solve(schur, -problem.q - zrw)  # predictor: Rc = -ZS
    ds = rp + fd.T @ dv
    dz = -z - sym(blockwise(lambda a, b, c: a @ b @ c, z, ds, w))
    apa, ada = step(s, ds), step(z, dz)
    sigma = min(1.0, (float((s + apa * ds) @ (z + ada * dz)) / problem.ntot / mu) ** 3)
    e = blockwise(lambda a, b, c: a @ b @ c, dz, ds, w)  # corrector: Rc W = sigma mu W - Z - dZa dSa W
    smw = sigma * mu * w - z
    dv = np.linalg.solve(schur, fd @ (smw - e) - rd - zrw)
    ds = rp + fd.T @ dv
    dz = smw - sym(e + blockwise(lambda a, b, c: a @ b @ c, z, ds, w))
    ap, ad = step(s, ds), step(z, dz)
    return v + ap * dv, s + ap * ds, z + ad * dz, ap, ad


def test_one_compiled_iteration_is_the_numpy_iteration_of_the_method(problem: LmiProblem) -> None:
    it = _Iterate(problem, np.zeros(problem.m), np.stack([3.0 * problem.eye, 3.0 * problem.eye]))
    for _ in range(3):  # a few steps in, from the infeasible start
        assert it.step(it.progress().mu, 0.95, first=True)
    mu = it.progress().mu
    v, s, z, ap, ad = _numpy_iteration(problem, it.v.copy(), it.s.copy(), it.z.copy(), it.rp.copy(), it.rd.copy(), mu)
    assert it.step(mu, 0.95, first=True)
    assert it.info[0] == pytest.approx(ap, rel=1e-6) and it.info[1] == pytest.approx(ad, rel=1e-6)
    for mine, ref in ((it.v, v), (it.s, s), (it.z, z)):
        np.testing.assert_allclose(mine, ref, rtol=1e-6, atol=1e-8 * np.abs(ref).max())
