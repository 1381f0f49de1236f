"""Pointwise tests of the GSH material law in gsh_dolfinx.material (issue "Foundation").

Every UFL quantity is evaluated at a point (tests/ufl_eval.py) and compared with an
independent numpy calculation written here from GSH_MODEL.md, never with
gsh_dolfinx.theory for the quantity under test. Each set of outputs is compiled once
per module (module-scoped fixtures); sweeps only change Constant values.

Sign conventions (GSH_MODEL.md): stress positive in compression, Delta = -tr u > 0,
u* = dev u, u_s = |u*|, pi = -dw/du.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from gsh_dolfinx import material
from gsh_dolfinx.params import Parameters

from ufl_eval import PointEvaluator

I3 = np.eye(3)


def approx(expected, rel=None, abs=0.0):
    """pytest.approx without its default absolute tolerance 1e-12: many values here are smaller."""
    return pytest.approx(expected, rel=rel, abs=abs)


# ---------------------------------------------------------------- numpy references
def np_rho_bar(p):
    return (20.0 * p.rho_lp - 11.0 * p.rho_cp) / 9.0                     # 2b-4


def np_B(rho, p):
    return p.B0 * ((rho - np_rho_bar(p)) / (p.rho_cp - rho)) ** 0.15     # 2b-4


def np_A(rho, p):
    return np_B(rho, p) / p.B_over_A


def np_b(rho, p):
    return p.b0 * (1.0 - rho / p.rho_cp) ** p.a                          # 2b-5


def dev(t):
    return t - np.trace(t) / 3.0 * I3


def np_stress_2b_2a(u, rho, p):
    """pi = P_Delta I + pi*, P_Delta = sqrt(D)(B D + A u_s^2/(2D)), pi* = -2 A sqrt(D) u* (C = D = 0)."""
    D = -np.trace(u)
    us = dev(u)
    s2 = np.sum(us * us)
    B, A = np_B(rho, p), np_A(rho, p)
    P = math.sqrt(D) * (B * D + A * s2 / (2.0 * D))
    pi_star = -2.0 * A * math.sqrt(D) * us
    return P * I3 + pi_star, P, 2.0 * A * math.sqrt(D) * math.sqrt(s2)


def np_energy(u, rho, p):
    D = -np.trace(u)
    s2 = np.sum(dev(u) ** 2)
    return math.sqrt(D) * (2.0 * np_B(rho, p) * D**2 / 5.0 + np_A(rho, p) * s2)   # 2b-2


def random_direction(rng):
    """A random unit deviator n (n:n = 1, tr n = 0)."""
    m = rng.normal(size=(3, 3))
    n = dev(0.5 * (m + m.T))
    return n / np.linalg.norm(n)


def strain(Delta, x, n):
    """u = -Delta I/3 + x Delta n: compression Delta, u_s/Delta = x along the unit deviator n."""
    return -Delta / 3.0 * I3 + x * Delta * n


def rel_err(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b))


# Axisymmetric unit deviators. u*_11 < 0 is the most compressive strain along axis 1,
# and pi* = -2 A sqrt(Delta) u* then has pi*_11 > 0 (compression positive): one major
# principal stress and two equal minor ones = triaxial COMPRESSION. The opposite sign
# is triaxial EXTENSION. tr(n^3) = -1/sqrt6 (compression), +1/sqrt6 (extension).
N_COMPRESSION = np.diag([-2.0, 1.0, 1.0]) / math.sqrt(6.0)
N_EXTENSION = -N_COMPRESSION


# ---------------------------------------------------------------- compiled forms
@pytest.fixture(scope="module")
def p():
    return Parameters()


def _elastic_outputs(p):
    def build(u, rho):
        return {
            "w": material.elastic_energy(u, rho, p),
            "pi": material.elastic_stress(u, rho, p),
            "P": material.elastic_pressure(u, rho, p),
            "pi_s": material.elastic_shear_stress(u, rho, p),
            "ratio": material.coulomb_yield_ratio(u, rho, p),
            "H6": material.hessian_matrix(u, rho, p),
            "H": material.energy_hessian(u, rho, p),
        }
    return build


@pytest.fixture(scope="module")
def ev3(p):
    """Default parameters, 3 x 3 strain."""
    return PointEvaluator({"u": (3, 3), "rho": ()}, _elastic_outputs(p))


@pytest.fixture(scope="module")
def ev2(p):
    """Default parameters, 2 x 2 strain (plane strain, padded by material.as_3d)."""
    return PointEvaluator({"u": (2, 2), "rho": ()},
                          lambda u, rho: {"pi": material.elastic_stress(u, rho, p),
                                          "P": material.elastic_pressure(u, rho, p),
                                          "pi_s": material.elastic_shear_stress(u, rho, p)})


C_OVER_B = 0.05   # small enough that the (Delta, u_s) block loses convexity first (see test)


@pytest.fixture(scope="module")
def pC():
    return Parameters().replace(C_over_B=C_OVER_B)


@pytest.fixture(scope="module")
def evC(pC):
    return PointEvaluator({"u": (3, 3), "rho": ()},
                          lambda u, rho: {"pi": material.elastic_stress(u, rho, pC),
                                          "H6": material.hessian_matrix(u, rho, pC)})


@pytest.fixture(scope="module")
def pFull():
    # every term of w_Delta on: third invariant (2b-6) and the paper's Fig. 1 D's (2b-5a)
    return Parameters().replace(C_over_B=0.05, D1=1.0, D2=2.0, D3=2.0)


@pytest.fixture(scope="module")
def evFull(pFull):
    return PointEvaluator({"u": (3, 3), "rho": ()},
                          lambda u, rho: {"w": material.elastic_energy(u, rho, pFull),
                                          "pi": material.elastic_stress(u, rho, pFull)})


@pytest.fixture(scope="module")
def evRho(p):
    """Density laws and granular heat: B, A, b, s_g, w_T, P_T as functions of (rho, T_g, s_g)."""
    return PointEvaluator({"rho": (), "T": (), "s": ()},
                          lambda rho, T, s: {
                              "B": material.stiffness_B(rho, p),
                              "A": material.stiffness_A(rho, p),
                              "b": material.granular_heat_coefficient(rho, p),
                              "s_g": material.granular_entropy(rho, T, p),
                              "w_T": material.granular_heat_energy(rho, s, p),
                              "P_T": material.seismic_pressure(rho, T, p)})


# ---------------------------------------------------------------- 1. stress = 2b-2a
def _random_states(rng, count):
    """(u, rho): Delta log-uniform in [1e-5, 1e-2], u_s/Delta uniform in [0, 2] (ends included)."""
    states = []
    for k in range(count):
        Delta = 10.0 ** rng.uniform(-5.0, -2.0)
        x = 0.0 if k == 0 else 2.0 if k == 1 else rng.uniform(0.0, 2.0)
        rho = rng.uniform(1365.0, 1595.0)
        states.append((strain(Delta, x, random_direction(rng)), rho))
    return states


def test_stress_is_2b_2a_for_random_3d_strains(ev3, p):
    # Both sides are double-precision evaluations of the same function by different
    # operation sequences (symbolic derivative vs. printed formula), a few ulps each; the
    # contact regularisation shifts Delta by delta^2/(4 Delta^2) <= 2.5e-15 at Delta = 1e-5.
    # So 1e-12 relative leaves a margin of ~100 while catching any wrong factor.
    rng = np.random.default_rng(2013)
    for u, rho in _random_states(rng, 60):
        out = ev3(u=u, rho=rho)
        pi, P, pi_s = np_stress_2b_2a(u, rho, p)
        assert rel_err(out["pi"], pi) < 1e-12
        assert out["P"] == approx(P, rel=1e-12)
        assert abs(out["pi_s"] - pi_s) < 1e-12 * (P + pi_s)   # pi_s = 0 for u_s = 0
        assert out["w"] == approx(np_energy(u, rho, p), rel=1e-12)


def test_stress_is_2b_2a_for_2d_strains_padded_to_3d(ev2, p):
    # A 2 x 2 strain is the upper-left block of a 3 x 3 tensor with u_i3 = 0 (plane
    # strain): Delta = -(u11 + u22), u*_33 = Delta/3 != 0, so pi_33 != 0 and
    # pi_13 = pi_23 = 0. Same tolerance argument as the 3D test.
    rng = np.random.default_rng(52)
    for _ in range(40):
        Delta = 10.0 ** rng.uniform(-5.0, -2.0)
        d, e = rng.uniform(-0.8, 0.8, size=2) * Delta
        u2 = np.array([[-Delta / 2 + d, e], [e, -Delta / 2 - d]])
        u3 = np.zeros((3, 3))
        u3[:2, :2] = u2
        rho = rng.uniform(1365.0, 1595.0)
        pi, P, pi_s = np_stress_2b_2a(u3, rho, p)
        out = ev2(u=u2, rho=rho)
        assert out["pi"].shape == (3, 3)
        assert rel_err(out["pi"], pi) < 1e-12
        assert abs(pi[2, 2] - P) > 1e-3 * P          # the out-of-plane deviator is really there
        assert out["P"] == approx(P, rel=1e-12)
        assert out["pi_s"] == approx(pi_s, rel=1e-12)


def test_stress_with_third_invariant_and_higher_order_terms(evFull, pFull):
    # w = w(2b-2) - C u_t^3/sqrt(D) - B0 (D1 D^3 + D2 D s^2 + D3 s^4), s^2 = u*:u*,
    # t = tr(u*^3). Differentiated by hand (d t/du = 3 dev(u*^2), d D/du = -I,
    # d s^2/du = 2 u*):
    #   -dw/du = pi(2b-2a) + C [3 dev(u*^2)/sqrt(D) + t I/(2 D^1.5)]
    #            + B0 [-(3 D1 D^2 + D2 s^2) I + 2 (D2 D + 2 D3 s^2) u*].
    # Tolerance as for 2b-2a; Delta >= 1e-4 keeps the D terms from cancelling the rest.
    p = pFull
    rng = np.random.default_rng(3)
    for _ in range(30):
        Delta = 10.0 ** rng.uniform(-4.0, -2.0)
        u = strain(Delta, rng.uniform(0.0, 1.5), random_direction(rng))
        rho = rng.uniform(1365.0, 1595.0)
        us = dev(u)
        s2, t = np.sum(us * us), np.trace(us @ us @ us)
        C = p.C_over_B * np_B(rho, p)
        pi0, _, _ = np_stress_2b_2a(u, rho, p)
        pi = (pi0 + C * (3.0 * dev(us @ us) / math.sqrt(Delta) + t * I3 / (2.0 * Delta**1.5))
              + p.B0 * (-(3 * p.D1 * Delta**2 + p.D2 * s2) * I3 + 2 * (p.D2 * Delta + 2 * p.D3 * s2) * us))
        w = (np_energy(u, rho, p) - C * t / math.sqrt(Delta)
             - p.B0 * (p.D1 * Delta**3 + p.D2 * Delta * s2 + p.D3 * s2**2))
        out = evFull(u=u, rho=rho)
        assert rel_err(out["pi"], pi) < 1e-12
        assert out["w"] == approx(w, rel=1e-12)


# ---------------------------------------------------------------- 2. Coulomb yield (2b-3)
def test_largest_stress_ratio_is_sqrt_2A_over_B(ev3, p):
    rng = np.random.default_rng(7)
    n = random_direction(rng)
    Delta, rho = 1e-3, p.rho_ref
    limit = math.sqrt(2.0 / p.B_over_A)                       # sqrt(2A/B)

    def ratio(x):
        out = ev3(u=strain(Delta, x, n), rho=rho)
        assert out["ratio"] == approx(out["pi_s"] / out["P"] / limit, rel=1e-13)
        return out["pi_s"] / out["P"]

    h = 0.01
    xs = np.arange(0.0, 4.0 + h / 2, h)
    values = np.array([ratio(x) for x in xs])
    # No grid point exceeds the bound (round-off of the ratio is a few 1e-16).
    assert values.max() <= limit * (1 + 1e-14)
    k = int(values.argmax())
    # Refine between the grid neighbours. The maximum is quadratic, so the value there
    # is found to round-off (~1e-15) while its location only to ~sqrt(1e-15) ~ 3e-8.
    res = optimize.minimize_scalar(lambda x: -ratio(x), bounds=(xs[k] - h, xs[k] + h),
                                   method="bounded", options={"xatol": 1e-12})
    assert -res.fun == approx(limit, rel=1e-12)
    assert res.x == approx(math.sqrt(2.0 * p.B_over_A), rel=1e-6)


@pytest.mark.parametrize("Delta, direction", [(1e-4, "random"), (1e-2, "axisymmetric")])
def test_hessian_loses_convexity_at_sqrt_2B_over_A(ev3, p, Delta, direction):
    n = random_direction(np.random.default_rng(11)) if direction == "random" else N_COMPRESSION
    rho = 1450.0

    def lam_min(x):
        return material.smallest_eigenvalue(ev3(u=strain(Delta, x, n), rho=rho)["H6"])[0]

    assert lam_min(1.0) > 0 and lam_min(3.0) < 0
    # The eigenvalue is linear in x near the root with slope ~ B sqrt(Delta) and
    # round-off ~1e-15 of that, so bisection to 1e-13 pins the root far below 1e-6.
    x0 = optimize.bisect(lam_min, 1.0, 3.0, xtol=1e-13)
    assert x0 == approx(math.sqrt(2.0 * p.B_over_A), rel=1e-6)


def test_hessian_matrix_is_mandel_form_of_energy_hessian(ev3, p):
    # Independent check of the 6x6 reading: H6_ab = E_a : H : E_b with the orthonormal
    # symmetric basis, and eigenvalues of the quadratic form u -> u:H:u on symmetric u.
    rng = np.random.default_rng(5)
    u = strain(1e-3, 0.7, random_direction(rng))
    out = ev3(u=u, rho=1500.0)
    E = material.SYM_BASIS
    H6 = np.einsum("aij,ijkl,bkl->ab", E, out["H"], E)
    assert rel_err(out["H6"], H6) < 1e-13
    # central difference of the numpy stress along a symmetric direction e: -dpi/du [e]
    e = random_direction(rng) + 0.3 * I3
    h = 1e-7 * 1e-3
    dpi = (np_stress_2b_2a(u + h * e, 1500.0, p)[0] - np_stress_2b_2a(u - h * e, 1500.0, p)[0]) / (2 * h)
    # truncation h^2 ~ 1e-20 relative, round-off eps/h*|u| ~ 1e-9: tolerance 1e-6
    assert rel_err(np.einsum("ijkl,kl->ij", out["H"], e), -dpi) < 1e-6


def test_shear_wave_speed_from_hessian_of_isotropic_prestress(ev3, p):
    # Acoustic tensor Q_ik = H_ijkl n_j n_l / rho of the symmetrised Hessian (rebuilt
    # from the Mandel matrix). For u = -Delta0 I/3 (u* = 0), H = 1.5 B sqrt(D) I(x)I
    # + 2 A sqrt(D) (I_sym - I(x)I/3), so Q has the shear eigenvalue A sqrt(D0)/rho
    # twice (c_qs^2 of GSH_MODEL.md) and (1.5 B + 4A/3) sqrt(D0)/rho once.
    rho = p.rho_ref
    Delta0 = (1e4 / np_B(rho, p)) ** (2.0 / 3.0)               # P = B Delta^1.5 = 10 kPa
    E = material.SYM_BASIS
    H6 = ev3(u=-Delta0 / 3.0 * I3, rho=rho)["H6"]
    H = np.einsum("ab,aij,bkl->ijkl", H6, E, E)
    n = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    Q = np.einsum("ijkl,j,l->ik", H, n, n) / rho
    eig = np.sort(np.linalg.eigvalsh(Q))
    sqD = math.sqrt(Delta0)
    cs2 = np_A(rho, p) * sqD / rho
    # few roundings in each: 1e-12 relative
    assert eig[:2] == approx([cs2, cs2], rel=1e-12)
    assert eig[2] == approx((1.5 * np_B(rho, p) + 4.0 * np_A(rho, p) / 3.0) * sqD / rho, rel=1e-12)


# ---------------------------------------------------------------- 3. seismic pressure
SEISMIC_STATES = [(rho, T) for rho in (1365.0, 1450.0, 1500.0, 1590.0, 1599.0)
                  for T in (1e-6, 1e-3, 1.0)]


def test_seismic_pressure_is_minus_d_wV_dV_at_fixed_mass_and_entropy(evRho, p):
    def w_T(rho, s):                                          # w_T = s_g^2/(2 rho b), 2b-2
        return s**2 / (2.0 * rho * np_b(rho, p))

    for rho, T in SEISMIC_STATES:
        M, S = rho, rho * np_b(rho, p) * T                    # mass and entropy in V = 1

        def F(V):
            return V * w_T(M / V, S / V)

        # F varies on the scale V ~ (rho_cp - rho)/rho_cp (b's base 1 - rho/rho_cp);
        # step 1e-3 of it: fourth-order truncation ~1e-12; round-off eps F/(h F') with
        # F'/F ~ a rho/(rho_cp - rho): ~1e-16/(1e-3 a) ~ 1e-12. Tolerance 1e-8.
        h = 1e-3 * (p.rho_cp - rho) / p.rho_cp
        dF = (F(1 - 2 * h) - 8 * F(1 - h) + 8 * F(1 + h) - F(1 + 2 * h)) / (12 * h)
        printed = rho**2 * p.a * np_b(rho, p) * T**2 / (2.0 * (p.rho_cp - rho))   # 2b-5
        out = evRho(rho=rho, T=T, s=S)
        assert out["P_T"] == approx(-dF, rel=1e-8)
        # symbolic derivative vs printed formula: a few roundings, 1e-12
        assert out["P_T"] == approx(printed, rel=1e-12)
        assert out["s_g"] == approx(S, rel=1e-14)
        assert out["w_T"] == approx(w_T(rho, S), rel=1e-14)
        assert out["w_T"] == approx(rho * np_b(rho, p) * T**2 / 2.0, rel=1e-13)


# ---------------------------------------------------------------- 4. third invariant yield
def _yield_limit_numpy(kind, p):
    """u_s/Delta where the (Delta, u_s) Hessian of w(Delta, u_s; Lode) turns singular.

    Along u = -Delta I/3 + u_s n (n an axisymmetric unit deviator, tr n^3 = k = -+1/sqrt6),
    w/B = (2/5) D^2.5 + a s^2 D^0.5 - c k s^3 D^-0.5, a = A/B, c = C/B (2b-6).
    Dividing the second derivatives by B sqrt(D) and writing x = s/D:
      w_DD = 3/2 - a x^2/4 - (3/4) c k x^3,   w_Ds = a x + (3/2) c k x^2,
      w_ss = 2a - 6 c k x.
    The map (D, s) -> u is linear, so this block is the 6x6 Hessian restricted to span(I, n)
    (Sylvester). The other four deviatoric directions m decouple (tr(n^2 m) = 0, n:m = 0)
    with eigenvalues sqrt(D) (2A - 6 C x tr(n m^2)); tr(n m^2) <= 1/sqrt6, so they stay
    positive for x < a/(sqrt6 c) = 4.9 at c = 0.05, beyond both limits found here.
    """
    a, c = 1.0 / p.B_over_A, p.C_over_B
    k = {"compression": -1.0, "extension": 1.0}[kind] / math.sqrt(6.0)

    def det(x):
        wDD = 1.5 - a * x**2 / 4 - 0.75 * c * k * x**3
        wDs = a * x + 1.5 * c * k * x**2
        wss = 2 * a - 6 * c * k * x
        return wDD * wss - wDs**2

    x = optimize.brentq(det, 0.5, 3.0, xtol=1e-15, rtol=1e-15)
    assert x < a / (math.sqrt(6.0) * c)                     # the (D, s) block goes first
    return x


def _check_numpy_block_by_finite_differences(kind, p, x):
    # the hand-derived block against a finite-difference Hessian of w(D, s) at the limit
    a, c = 1.0 / p.B_over_A, p.C_over_B
    k = {"compression": -1.0, "extension": 1.0}[kind] / math.sqrt(6.0)

    def w(D, s):
        return 0.4 * D**2.5 + a * s**2 * D**0.5 - c * k * s**3 * D**-0.5

    D, s, h = 1.0, x, 1e-4
    wDD = (w(D + h, s) - 2 * w(D, s) + w(D - h, s)) / h**2
    wss = (w(D, s + h) - 2 * w(D, s) + w(D, s - h)) / h**2
    wDs = (w(D + h, s + h) - w(D + h, s - h) - w(D - h, s + h) + w(D - h, s - h)) / (4 * h**2)
    # truncation h^2 ~ 1e-8, round-off eps/h^2 ~ 1e-8 of entries of size ~1: det ~ 0 to 1e-6
    assert abs(wDD * wss - wDs**2) < 1e-6


def test_third_invariant_yield_differs_between_triaxial_compression_and_extension(evC, pC):
    Delta, rho = 1e-3, 1500.0
    limits = {}
    for kind, n in (("compression", N_COMPRESSION), ("extension", N_EXTENSION)):
        x_np = _yield_limit_numpy(kind, pC)
        _check_numpy_block_by_finite_differences(kind, pC, x_np)

        def lam_min(x):
            return material.smallest_eigenvalue(evC(u=strain(Delta, x, n), rho=rho)["H6"])[0]

        # the full 6x6 smallest eigenvalue vanishes at the numpy limit: relative to the
        # largest eigenvalue, the residual is round-off (1e-15) plus the slope times the
        # root's round-off (1e-15): 1e-11
        H6 = evC(u=strain(Delta, x_np, n), rho=rho)["H6"]
        assert abs(lam_min(x_np)) < 1e-11 * np.abs(np.linalg.eigvalsh(H6)).max()
        x_ufl = optimize.bisect(lam_min, 0.5, 3.0, xtol=1e-13)
        assert x_ufl == approx(x_np, rel=1e-6)
        limits[kind] = x_ufl
    # C > 0 adds energy in triaxial compression (tr u*^3 < 0) and removes it in extension,
    # so compression yields later; the two differ by far more than the 1e-6 tolerance.
    assert limits["compression"] > math.sqrt(2 * pC.B_over_A) > limits["extension"]
    assert limits["compression"] - limits["extension"] > 0.1


def test_third_invariant_stress_in_the_lode_directions(evC, pC):
    # with C > 0 the stress along an axisymmetric strain is still axisymmetric and
    # collinear with u*; its value from the hand derivative (see the Full-energy test)
    rho, Delta = 1500.0, 1e-3
    for n in (N_COMPRESSION, N_EXTENSION):
        u = strain(Delta, 1.2, n)
        us = dev(u)
        C = pC.C_over_B * np_B(rho, pC)
        pi = (np_stress_2b_2a(u, rho, pC)[0]
              + C * (3 * dev(us @ us) / math.sqrt(Delta) + np.trace(us @ us @ us) * I3 / (2 * Delta**1.5)))
        out = evC(u=u, rho=rho)["pi"]
        assert rel_err(out, pi) < 1e-12
        assert out[1, 1] == approx(out[2, 2], rel=1e-13) and abs(out[0, 1]) < 1e-9 * abs(out[0, 0])


# ---------------------------------------------------------------- 5. density laws
@pytest.mark.parametrize("rho", [1066.7 + 1.0, 1361.0, 1450.0, 1500.0, 1580.0, 1599.9])
def test_density_laws_B_and_b(evRho, p, rho):
    # rho_bar = (20 rho_lp - 11 rho_cp)/9 = 1066.67 for the default set
    assert p.rho_bar == approx(np_rho_bar(p), rel=1e-15)
    out = evRho(rho=rho, T=1e-3, s=0.0)
    # one pow and a few roundings: 1e-13
    assert out["B"] == approx(np_B(rho, p), rel=1e-13)
    assert out["A"] == approx(np_B(rho, p) * 3.0 / 5.0, rel=1e-13)   # B/A = 5/3
    assert out["b"] == approx(np_b(rho, p), rel=1e-13)


def test_B_vanishes_at_rho_bar_and_diverges_at_close_packing(evRho, p):
    rb = np_rho_bar(p)
    assert evRho(rho=rb + 1e-9 * p.rho_cp)["B"] < 1e-1 * p.B0          # ((1e-9 ...)^0.15 ~ 0.04
    assert evRho(rho=p.rho_cp * (1 - 1e-12))["B"] > 10 * p.B0


# ---------------------------------------------------------------- 6. contact regularisation
def _regularised_reference(u, rho, p):
    """Stress of w(D+) with D+ = (D + sqrt(D^2 + d^2))/2, evaluated cancellation-free.

    pi = (dw/dD+)(dD+/dD) I - 2 A sqrt(D+) u*, dw/dD+ = sqrt(D+)(B D+ + A s^2/(2 D+)),
    dD+/dD = D+/sqrt(D^2 + d^2).
    """
    D, d = -np.trace(u), p.Delta_reg
    root = math.hypot(D, d)
    Dp = (D + root) / 2 if D > 0 else d**2 / (2 * (root - D))
    us = dev(u)
    s2 = np.sum(us * us)
    B, A = np_B(rho, p), np_A(rho, p)
    P = math.sqrt(Dp) * (B * Dp + A * s2 / (2 * Dp)) * Dp / root
    return P * I3 - 2 * A * math.sqrt(Dp) * us, P


@pytest.mark.parametrize("Delta", [0.0, -1e-9, -1e-3, -1e-2])
@pytest.mark.parametrize("shear", [0.0, 1e-3])
def test_tension_gives_finite_small_stress(ev3, p, Delta, shear):
    rng = np.random.default_rng(17)
    u = -Delta / 3 * I3 + shear * random_direction(rng)
    rho = 1500.0
    out = ev3(u=u, rho=rho)
    for name in ("w", "pi", "P", "pi_s", "H6", "H"):
        assert np.all(np.isfinite(out[name])), name
    assert out["w"] >= 0.0
    pi_ref, P_ref = _regularised_reference(u, rho, p)
    # the UFL stress is that of the regularised energy; at Delta = 0 and with shear it
    # is large (A u_s^2/sqrt(delta)) but finite. Few roundings: 1e-12.
    assert rel_err(out["pi"], pi_ref) < 1e-12
    if Delta <= -1e-3:
        # No tension: D+ ~ delta^2/(4|D|), so |pi| ~ A u_s^2 sqrt(D+)/|D| + 2 A sqrt(D+) u_s,
        # ~1e-9 of the stress B |D|^1.5 the same strain would give in compression.
        assert np.abs(out["pi"]).max() < 1e-8 * np_B(rho, p) * abs(Delta) ** 1.5
        assert np.abs(out["pi"]).max() < 1e-4            # Pa


def test_tension_stress_decreases_with_tension(ev3):
    n = N_EXTENSION
    mags = [np.abs(ev3(u=-D / 3 * I3 + 1e-3 * n, rho=1500.0)["pi"]).max() for D in (-1e-4, -1e-3, -1e-2)]
    assert mags[0] > mags[1] > mags[2] > 0.0


@pytest.mark.parametrize("Delta", [1e-6, 1e-5, 1e-3])
@pytest.mark.parametrize("x", [0.0, 0.5, 1.5])
def test_compression_is_unaffected_by_regularisation(ev3, p, Delta, x):
    # relative change of Delta is delta^2/(4 Delta^2) <= 2.5e-13 at Delta = 1e-6 (delta = 1e-12)
    u = strain(Delta, x, random_direction(np.random.default_rng(23)))
    out = ev3(u=u, rho=1500.0)
    assert rel_err(out["pi"], np_stress_2b_2a(u, 1500.0, p)[0]) < 1e-12
