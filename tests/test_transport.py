"""Transport coefficients (gsh_dolfinx.transport) and closed forms (gsh_dolfinx.theory).

Each coefficient is checked against its formula in GSH_MODEL.md ("Transport
coefficients") written out here in numpy, with every density exponent set to a
distinct non-default value so that a swapped or ignored exponent shows. The
closed forms of theory.py are checked against the equations they solve.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gsh_dolfinx import theory, transport
from gsh_dolfinx.params import Parameters

from ufl_eval import PointEvaluator

# polystyrene exponents for gamma1 and eta1 (GSH_MODEL.md); the others distinct and non-zero
EXPONENTS = dict(n_gamma1=-0.5, n_eta1=-1.5, n_alpha=0.7, n_alpha1=1.3, n_lam=0.9, n_lam1=1.1,
                 n_zeta1=0.4, n_kappa1=-0.3, n_gamma0=0.6)
DENSITIES = [1365.0, 1450.0, 1500.0, 1560.0, 1599.0]
TEMPERATURES = [1e-9, 1e-6, 1e-3, 0.5]


def approx(expected, rel=None, abs=0.0):
    """pytest.approx without its default absolute tolerance 1e-12: many values here are smaller."""
    return pytest.approx(expected, rel=rel, abs=abs)


@pytest.fixture(scope="module")
def pp():
    return Parameters().replace(**EXPONENTS)


def factor(rho, p, n):
    return ((p.rho_cp - rho) / (p.rho_cp - p.rho_ref)) ** n


def expected(T, rho, p):
    """Every coefficient of transport.py from GSH_MODEL.md, by hand."""
    sat = T / (p.T_alpha + T)                                  # 2c-3
    g0 = p.gamma0 * factor(rho, p, p.n_gamma0)
    g1 = p.gamma1 * factor(rho, p, p.n_gamma1)
    return {
        "alpha": p.alpha_bar * factor(rho, p, p.n_alpha) * sat,
        "alpha1": p.alpha1_bar * factor(rho, p, p.n_alpha1) * sat,
        "lambda": p.lam * factor(rho, p, p.n_lam),
        "lambda1": p.lam1 * factor(rho, p, p.n_lam1),
        "eta1": p.eta1 * factor(rho, p, p.n_eta1),
        "zeta1": p.zeta1 * factor(rho, p, p.n_zeta1),
        "kappa1": p.kappa1 * factor(rho, p, p.n_kappa1),
        "gamma0": g0,
        "gamma1": g1,
        "eta_g": p.eta1 * factor(rho, p, p.n_eta1) * T,
        "zeta_g": p.zeta1 * factor(rho, p, p.n_zeta1) * T,
        "kappa": p.kappa1 * factor(rho, p, p.n_kappa1) * T,
        "R": g0 * T + g1 * T**2,                               # (gamma0 + gamma1 T) T, 2c-5
    }


def computed(T, rho, p):
    t = transport
    return {
        "alpha": t.alpha(T, rho, p), "alpha1": t.alpha1(T, rho, p),
        "lambda": t.shear_relaxation(rho, p), "lambda1": t.compression_relaxation(rho, p),
        "eta1": t.eta1(rho, p), "zeta1": t.zeta1(rho, p), "kappa1": t.kappa1(rho, p),
        "gamma0": t.gamma0(rho, p), "gamma1": t.gamma1(rho, p),
        "eta_g": t.shear_viscosity(T, rho, p), "zeta_g": t.bulk_viscosity(T, rho, p),
        "kappa": t.conductivity(T, rho, p), "R": t.temperature_relaxation(T, rho, p),
    }


@pytest.fixture(scope="module")
def ev(pp):
    return PointEvaluator({"T": (), "rho": ()}, lambda T, rho: computed(T, rho, pp))


def test_transport_coefficients_in_ufl(ev, pp):
    # one pow per coefficient and a few roundings: 1e-13 relative
    for rho in DENSITIES:
        for T in TEMPERATURES:
            out = ev(T=T, rho=rho)
            for name, value in expected(T, rho, pp).items():
                assert out[name] == approx(value, rel=1e-13), (name, rho, T)


def test_transport_coefficients_at_the_reference_density_are_the_parameters(ev, pp):
    out = ev(T=1e-3, rho=pp.rho_ref)
    for name, value in dict(lambda_=pp.lam, lambda1=pp.lam1, eta1=pp.eta1, zeta1=pp.zeta1,
                            kappa1=pp.kappa1, gamma0=pp.gamma0, gamma1=pp.gamma1).items():
        assert out[name.rstrip("_")] == approx(value, rel=1e-14)
    # polystyrene: gamma1 ~ (rho_cp - rho)^-0.5, eta1 ~ (rho_cp - rho)^-1.5
    lo, hi = ev(T=1e-3, rho=1500.0), ev(T=1e-3, rho=1550.0)    # rho_cp - rho: 100 -> 50
    assert hi["gamma1"] / lo["gamma1"] == approx(2.0**0.5, rel=1e-13)
    assert hi["eta1"] / lo["eta1"] == approx(2.0**1.5, rel=1e-13)


@pytest.mark.parametrize("exponents", [{}, EXPONENTS], ids=["default", "polystyrene"])
def test_transport_coefficients_as_plain_floats(exponents):
    # transport.py also takes plain floats (used by closed forms); n = 0 returns 1.0
    p = Parameters().replace(**exponents)
    for rho in DENSITIES:
        for T in TEMPERATURES:
            got = computed(T, rho, p)
            for name, value in expected(T, rho, p).items():
                assert float(got[name]) == approx(value, rel=1e-13), (name, rho, T)


def test_alpha_saturates():
    p = Parameters()
    assert transport.alpha(p.T_alpha, p.rho_ref, p) == approx(p.alpha_bar / 2, rel=1e-15)
    assert transport.alpha(1e6 * p.T_alpha, p.rho_ref, p) == approx(p.alpha_bar, rel=1e-5)


def test_theory_coefficients_match_the_formulas(pp):
    # theory.py repeats the density laws in plain floats for the closed forms
    for rho in DENSITIES:
        e = expected(1e-4, rho, pp)
        assert theory.alpha(1e-4, rho, pp) == approx(e["alpha"], rel=1e-13)
        assert theory.alpha1(1e-4, rho, pp) == approx(e["alpha1"], rel=1e-13)
        assert theory.lam(rho, pp) == approx(e["lambda"], rel=1e-13)
        assert theory.lam1(rho, pp) == approx(e["lambda1"], rel=1e-13)
        b = pp.b0 * (1 - rho / pp.rho_cp) ** pp.a
        assert theory.b(rho, pp) == approx(b, rel=1e-13)
        assert theory.tau_T(rho, pp) == approx(rho * b / e["gamma1"], rel=1e-13)
        rho_bar = (20 * pp.rho_lp - 11 * pp.rho_cp) / 9
        B = pp.B0 * ((rho - rho_bar) / (pp.rho_cp - rho)) ** 0.15
        assert theory.stiffness_B(rho, pp) == approx(B, rel=1e-13)
        assert theory.seismic_pressure(0.1, rho, pp) == approx(
            rho**2 * pp.a * b * 0.01 / (2 * (pp.rho_cp - rho)), rel=1e-13)


# ---------------------------------------------------------------- 8. steady temperature (2c-6)
SHEAR_RATES = [0.0, 1e-8, 1e-6, 1e-4, 1e-2, 1.0, 1e2, 1e4]


@pytest.mark.parametrize("rho", [1450.0, 1500.0, 1590.0])
@pytest.mark.parametrize("v_ll", [0.0, 0.3])
def test_steady_temperature_solves_2c_6(pp, rho, v_ll):
    e = expected(1.0, rho, pp)
    for v_s in SHEAR_RATES:
        T = theory.steady_temperature(v_s, v_ll, rho, pp)
        source = e["eta1"] * v_s**2 + e["zeta1"] * v_ll**2
        assert T >= 0.0
        # residual of gamma1 T^2 + gamma0 T = source: both sides positive, a few roundings
        # (the cancellation-free root has no cancellation to lose digits to): 1e-13
        assert e["gamma1"] * T**2 + e["gamma0"] * T == approx(source, rel=1e-13)


def test_steady_temperature_limits():
    p = Parameters()
    rho = p.rho_ref
    g0, g1, eta1 = p.gamma0, p.gamma1, p.eta1                  # exponents play no role at rho_ref
    for v_s in (1e-2, 1.0, 100.0):
        # hypoplastic: T/T_h = sqrt(1 + eps^2) - eps = 1 - eps + O(eps^2),
        # eps = gamma0/(2 sqrt(gamma1 eta1 v_s^2)) (5e-5 .. 5e-9 here)
        T = theory.steady_temperature(v_s, 0.0, rho, p)
        T_h = v_s * math.sqrt(eta1 / g1)
        eps = g0 / (2 * math.sqrt(g1 * eta1) * v_s)
        assert (1 - T / T_h) / eps == approx(1.0, abs=2 * eps + 1e-16 / eps)
    for v_s in (1e-8, 1e-7, 1e-6):
        # quasi-elastic: T/T_q = 2/(1 + sqrt(1 + 4 mu)) = 1 - mu + O(mu^2),
        # mu = gamma1 eta1 v_s^2/gamma0^2 (7e-5 .. 7e-9 here)
        T = theory.steady_temperature(v_s, 0.0, rho, p)
        T_q = eta1 * v_s**2 / g0
        mu = g1 * eta1 * v_s**2 / g0**2
        assert (1 - T / T_q) / mu == approx(1.0, abs=3 * mu + 1e-16 / mu)


def test_steady_temperature_without_linear_relaxation_at_rest():
    p = Parameters().replace(gamma0=0.0)
    assert theory.steady_temperature(0.0, 0.0, p.rho_ref, p) == 0.0


# ---------------------------------------------------------------- 8. telegraph roots (ew4)
Q_VALUES = [0.0, 1e-8, 1e-5, 1e-3, 1.0, 30.0, 1e3]
T_AMBIENT = [1e-7, 1e-4]


@pytest.mark.parametrize("q", Q_VALUES)
@pytest.mark.parametrize("T_a", T_AMBIENT)
def test_telegraph_roots_solve_the_dispersion_relation(pp, q, T_a):
    c, lamT = _telegraph_setup(pp, T_a)                    # c = (1-alpha) c_qs, lambda T_a
    roots = theory.telegraph_roots(q, 1e-4, T_a, 1450.0, pp)
    assert roots.shape == (2,)
    scale = c**2 * q**2 + lamT**2                                           # size of the terms
    for w in roots:
        # modes exp(i q x - i w t) of (d_t^2 + lambda T d_t) u = c^2 d_x^2 u
        assert abs(c**2 * q**2 - (w**2 + 1j * w * lamT)) < 1e-12 * scale
        assert w.imag <= 0.0                                                # no growth
    # the two roots are the two solutions (sum and product of the quadratic)
    assert abs(roots.sum() + 1j * lamT) < 1e-12 * math.sqrt(scale)
    assert abs(roots.prod() + c**2 * q**2) < 1e-12 * scale
    if c * q > lamT / 2:                                                    # underdamped
        assert roots[0].imag == approx(-lamT / 2, rel=1e-12)
        assert abs(roots[0].real) == approx(math.sqrt(c**2 * q**2 - lamT**2 / 4), rel=1e-12)
    else:                                                                   # overdamped
        assert np.all(np.abs(roots.real) <= 1e-12 * math.sqrt(scale))        # no oscillation


def _telegraph_setup(pp, T_a, rho=1450.0, Delta0=1e-4):
    e = expected(T_a, rho, pp)
    rho_bar = (20 * pp.rho_lp - 11 * pp.rho_cp) / 9
    A = pp.B0 * ((rho - rho_bar) / (pp.rho_cp - rho)) ** 0.15 / pp.B_over_A
    return (1 - e["alpha"]) * math.sqrt(A * math.sqrt(Delta0) / rho), e["lambda"] * T_a


def test_telegraph_slow_root_in_the_diffusive_limit(pp):
    # Overdamped, c q << lambda T: the slow root is -i c^2 q^2/(g + sqrt(g^2 - c^2 q^2)),
    # g = lambda T/2 (the cancellation-free form of the quadratic's small root), and to
    # leading order the diffusion rate -i c^2 q^2/(lambda T) (rel. error (c q/(lambda T))^2).
    # A double-precision root is good to ~1e-15 relative; 1e-12 leaves margin.
    for T_a, q in [(1e-7, 1e-8), (1e-4, 1e-5), (1e-4, 1e-8)]:
        c, lamT = _telegraph_setup(pp, T_a)
        g = lamT / 2
        assert c * q < 1e-3 * lamT
        slow = min(theory.telegraph_roots(q, 1e-4, T_a, 1450.0, pp), key=abs)
        assert slow == approx(-1j * c**2 * q**2 / lamT, rel=2 * (c * q / lamT) ** 2 + 1e-12)
        assert slow == approx(-1j * c**2 * q**2 / (g + math.sqrt(g**2 - c**2 * q**2)), rel=1e-12)


def test_telegraph_damping_regimes_are_both_exercised(pp):
    # the q values above reach the underdamped and the strongly overdamped side at each T_a
    for T_a in T_AMBIENT:
        c, lamT = _telegraph_setup(pp, T_a)
        assert theory.telegraph_speed(1e-4, T_a, 1450.0, pp) == approx(c, rel=1e-13)
        assert any(0 < c * q < 1e-3 * lamT for q in Q_VALUES)
        assert any(c * q > lamT / 2 for q in Q_VALUES)


# ---------------------------------------------------------------- critical state (3b-3a..3b-4a)
@pytest.mark.parametrize("v_s", [1e-4, 1.0, 30.0])
def test_critical_state_is_stationary_and_its_stress_is_2c_2(pp, v_s):
    rho = 1480.0
    cs = theory.critical_state(v_s, rho, pp)
    e = expected(cs.T_g, rho, pp)
    T = cs.T_g
    # T_g solves 2c-6 at v_ll = 0
    assert e["gamma1"] * T**2 + e["gamma0"] * T == approx(e["eta1"] * v_s**2, rel=1e-13)
    # u* = u_c n, v* = v_s n along one unit deviator n; with v_ll = 0 the evolution equations
    #   d_t u* = (1-alpha) v* - lambda T u*,   d_t Delta = alpha1 u*:v* - lambda1 T Delta
    # are stationary:
    n = np.diag([1.0, -1.0, 0.0]) / math.sqrt(2.0)                         # simple shear axes
    assert (1 - e["alpha"]) * v_s - e["lambda"] * T * cs.u_s == approx(0.0, abs=1e-13 * v_s)
    assert e["alpha1"] * cs.u_s * v_s - e["lambda1"] * T * cs.Delta == approx(
        0.0, abs=1e-13 * e["alpha1"] * cs.u_s * v_s)
    # total stress of 2c-2, as a tensor
    rho_bar = (20 * pp.rho_lp - 11 * pp.rho_cp) / 9
    B = pp.B0 * ((rho - rho_bar) / (pp.rho_cp - rho)) ** 0.15
    A = B / pp.B_over_A
    D, u_star = cs.Delta, cs.u_s * n
    P_D = math.sqrt(D) * (B * D + A * cs.u_s**2 / (2 * D))
    pi = P_D * np.eye(3) - 2 * A * math.sqrt(D) * u_star
    b = pp.b0 * (1 - rho / pp.rho_cp) ** pp.a
    P_T = rho**2 * pp.a * b * T**2 / (2 * (pp.rho_cp - rho))
    sigma = ((1 - e["alpha"]) * pi + P_T * np.eye(3) - e["alpha1"] * P_D * u_star
             - e["eta_g"] * v_s * n)
    assert cs.P == approx(np.trace(sigma) / 3, rel=1e-12)
    s_dev = sigma - np.trace(sigma) / 3 * np.eye(3)
    assert cs.sigma_s == approx(np.linalg.norm(s_dev), rel=1e-12)
