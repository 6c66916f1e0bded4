"""The vehicle matrices against the equations of docs/vehicle.md ("Equations"), term by term."""

import numpy as np
import pytest
from railmpc_core.params import load_params
from railmpc_core.vehicle import continuous_model, discrete_model, discretise, modal_frequencies
from scipy.linalg import expm


def rhs(p, x, u, w):
    """dx/dt and y written straight from the equations in reference/vehicle.md (independent of vehicle.py)."""
    mv, iv, mb, lv = p.body_mass, p.body_pitch_inertia, p.bogie_mass, p.half_bogie_spacing
    ks, kr, cs = p.secondary_stiffness, p.relaxation_stiffness, p.relaxation_damping
    kp, cp = p.primary_stiffness, p.primary_damping
    z3c_d, th_d, z1l_d, z1r_d, d3l, d3r, d2l, d2r, d1l, d1r = x
    fl = -ks * d3l - kr * (d3l - d2l) + u[0]
    fr = -ks * d3r - kr * (d3r - d2r) + u[1]
    z3c_dd = (fl + fr) / mv
    th_dd = lv * (fl - fr) / iv
    z1l_dd = (-fl - kp * d1l - cp * (z1l_d - w[0])) / mb
    z1r_dd = (-fr - kp * d1r - cp * (z1r_d - w[1])) / mb
    dx = [
        z3c_dd, th_dd, z1l_dd, z1r_dd,
        z3c_d + lv * th_d - z1l_d, z3c_d - lv * th_d - z1r_d,
        kr / cs * (d3l - d2l), kr / cs * (d3r - d2r),
        z1l_d - w[0], z1r_d - w[1],
    ]  # fmt: skip
    y = [z3c_dd, z3c_dd + lv * th_dd, z3c_dd - lv * th_dd, d3l, d3r]
    return np.array(dx), np.array(y)


def jacobians(p):
    """Columns of the (linear) equations by unit perturbation of each state, input and disturbance."""
    zero_x, zero2 = np.zeros(10), np.zeros(2)
    cols = lambda f, n: np.column_stack([f(np.eye(n)[i]) for i in range(n)])  # noqa: E731
    a = cols(lambda e: rhs(p, e, zero2, zero2)[0], 10)
    c = cols(lambda e: rhs(p, e, zero2, zero2)[1], 10)
    b2 = cols(lambda e: rhs(p, zero_x, e, zero2)[0], 2)
    d1u = cols(lambda e: rhs(p, zero_x, e, zero2)[1], 2)
    b1 = cols(lambda e: rhs(p, zero_x, zero2, e)[0], 2)
    d1w = cols(lambda e: rhs(p, zero_x, zero2, e)[1], 2)
    return a, b1, b2, c, d1u, d1w


def test_matrices_equal_the_equations_term_by_term():
    p = load_params()
    m = continuous_model(p)
    a, b1, b2, c, d1u, d1w = jacobians(p)
    for name, mine, ref in [("A", m.A, a), ("B1", m.B1, b1), ("B2", m.B2, b2), ("C", m.C, c), ("D1u", m.D1u, d1u)]:
        np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-12, err_msg=name)
    assert np.all(d1w == 0.0)  # the paper's D1w = 0
    assert np.any(m.D1u != 0.0)  # body accelerations feel the actuator directly


def test_static_equilibrium_under_constant_force():
    """No gravity in the model, actuator forces are internal: at rest F_i = 0, so the secondary
    deflection is U_i/Ks at each end, the airspring node follows it, the primaries are unloaded."""
    p = load_params()
    m = continuous_model(p)
    u = np.array([3e3, -1.5e3])
    x_ss = np.linalg.solve(m.A, -m.B2 @ u)
    ks = p.secondary_stiffness
    expected = np.array([0, 0, 0, 0, u[0] / ks, u[1] / ks, u[0] / ks, u[1] / ks, 0, 0])
    np.testing.assert_allclose(x_ss, expected, atol=1e-12)
    d = discrete_model(p)
    np.testing.assert_allclose(np.linalg.solve(np.eye(10) - d.A, d.B2 @ u), expected, atol=1e-10)
    np.testing.assert_allclose(m.C @ x_ss + m.D1u @ u, [0, 0, 0, u[0] / ks, u[1] / ks], atol=1e-12)


def test_modal_frequencies_reference():
    # reference/vehicle.md: body bounce 0.68 Hz, pitch 0.85 Hz, bogie bounce 10.5 Hz.
    f = modal_frequencies(continuous_model(load_params()))
    assert len(f) == 4
    assert f[0] == pytest.approx(0.68, abs=0.005)
    assert f[1] == pytest.approx(0.85, abs=0.005)
    assert f[2:] == pytest.approx([10.5, 10.5], abs=0.05)


def test_zero_order_hold_is_exact():
    """With u, w held, x(dt) = e^{A dt} x0 + int_0^dt e^{A s} ds B v; checked against a fine RK4 integration."""
    p = load_params()
    m = continuous_model(p)
    dt = 0.002
    d = discretise(m, dt)
    rng = np.random.default_rng(0)
    x0, u, w = rng.standard_normal(10) * 1e-3, rng.standard_normal(2) * 1e3, rng.standard_normal(2) * 0.1
    f = lambda x: m.A @ x + m.B1 @ w + m.B2 @ u  # noqa: E731
    x, h = x0.copy(), dt / 2000
    for _ in range(2000):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(d.A @ x0 + d.B1 @ w + d.B2 @ u, x, rtol=1e-9, atol=1e-14)
    # entry-wise against scipy's expm, relative to the matrix's scale: entries of ~1e-20 next to ~1 carry
    # no information at rtol 1e-12 on their own (they differ at 2e-4 relative between BLAS builds)
    reference = expm(m.A * dt)
    np.testing.assert_allclose(d.A, reference, rtol=1e-12, atol=1e-13 * np.abs(reference).max())
    assert d.dt == dt
