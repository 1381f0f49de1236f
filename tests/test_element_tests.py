"""Homogeneous element tests on one cell against theory.py and an independent scipy ODE integration.

The independent integration below writes the homogeneous GSH equations of GSH_MODEL.md for
simple shear (u* along the xy basis tensor, v_ll = 0) with plain floats and the closed-form
stresses of theory.py (2b-2b, C = D = 0), and integrates them with scipy's Radau method. It
shares no code with the solver except the coefficient formulas of theory.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from mpi4py import MPI
from scipy.integrate import solve_ivp

from gsh_dolfinx import elements as el
from gsh_dolfinx import theory as th
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.model import Fields
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import shear

quiet_jit()


def quiet(*args, **kwargs) -> None:
    pass


# ----- the independent calculation -----

def shear_ode(gamma_dot: float, p: Parameters, rho: float):
    """Right-hand side of d/dt (s, Delta, T) for simple shear: s = u*_xy component, 2c-8, 2c-7xx, 2c-4."""
    v = gamma_dot / math.sqrt(2.0)            # signed v* component along the xy basis tensor
    fac = (p.rho_cp - rho) / (p.rho_cp - p.rho_ref)
    eta1, g0, g1 = p.eta1 * fac**p.n_eta1, p.gamma0 * fac**p.n_gamma0, p.gamma1 * fac**p.n_gamma1
    rho_b = rho * th.b(rho, p)

    def rhs(t, y):
        s, D, T = y
        return [(1 - th.alpha(T, rho, p)) * v - th.lam(rho, p) * T * s,
                th.alpha1(T, rho, p) * s * v - th.lam1(rho, p) * T * D,
                (eta1 * v**2 - g0 * T - g1 * T**2) / rho_b]
    return rhs


def ode_stresses(y: np.ndarray, gamma_dot: float, p: Parameters, rho: float) -> dict[str, np.ndarray]:
    """P and sigma_s of 2c-2/2c-2a from the closed-form elastic stresses (theory.py)."""
    s, D, T = y
    v = gamma_dot / math.sqrt(2.0)
    fac = (p.rho_cp - rho) / (p.rho_cp - p.rho_ref)
    P, sig = [], []
    for si, Di, Ti in zip(s, D, T):
        a, a1 = th.alpha(Ti, rho, p), th.alpha1(Ti, rho, p)
        PD = th.elastic_pressure(Di, abs(si), rho, p)
        # sigma* along the xy basis tensor: (1-alpha) pi* - alpha1 P_Delta u* - eta_g v*, pi* = -2 A sqrt(Delta) u*
        comp = -(1 - a) * 2 * th.stiffness_A(rho, p) * math.sqrt(Di) * si - a1 * PD * si \
            - p.eta1 * fac**p.n_eta1 * Ti * v
        P.append((1 - a) * PD + th.seismic_pressure(Ti, rho, p))
        sig.append(abs(comp))
    return dict(P=np.array(P), sigma_s=np.array(sig))


def shear_of(opts: shear.Options, p: Parameters) -> dict:
    """The solver's monotonic shear history."""
    return shear.shear_history(opts, p, None, quiet)["series"]


# ----- tests -----

@pytest.mark.mpi
def test_cell_probe_reads_the_isotropic_prestress():
    """At rest and T_g = 0 the cell holds P = P_Delta = B Delta0^1.5 = the requested pressure, sigma_s = 0."""
    p = Parameters()
    model = el.homogeneous_model(MPI.COMM_WORLD, p, el.simple_shear(lambda t: 0.0), 3e4, T0=0.0)
    cell = el.CellProbe(model)()
    assert cell["P"] == pytest.approx(3e4, rel=1e-12)        # round-off of Delta0 = (P/B)^(2/3)
    assert cell["Delta"] == pytest.approx(th.isotropic_compression(3e4, p.rho_ref, p), rel=1e-14)
    assert cell["sigma_s"] == 0.0 and cell["u_s"] == 0.0 and cell["T_g"] == 0.0


def test_simple_shear_kinematics():
    """v_s = gamma_dot/sqrt 2 for L = [[0, gamma_dot, 0], 0, 0] (GSH_MODEL.md conventions)."""
    L = el.simple_shear(lambda t: 3.0)(0.0)
    vstar = 0.5 * (L + L.T) - np.trace(L) / 3 * np.eye(3)
    assert np.sqrt(np.sum(vstar**2)) == pytest.approx(el.shear_rate(3.0), rel=1e-15)
    assert el.gamma_dot_of(el.shear_rate(3.0)) == pytest.approx(3.0, rel=1e-15)


def test_transient_shear_matches_independent_ode():
    """The whole transient (T_g rising from 1% of its steady value, u* from 2e-4) against scipy Radau."""
    p = Parameters()
    opts = shear.Options(rate=1.0, pressure=2e4, shear0=2e-4, T0_fraction=0.01, strain=0.03,
                         unload_strain=0.0, strain_step=1e-5, settle=False)
    series = shear_of(opts, p)
    rho = p.rho_ref
    y0 = [opts.shear0, th.isotropic_compression(opts.pressure, rho, p),
          opts.T0_fraction * th.steady_temperature(el.shear_rate(opts.rate), 0.0, rho, p)]
    t = series["t"]
    ref = solve_ivp(shear_ode(opts.rate, p, rho), (0, t[-1]), y0, method="Radau", t_eval=t,
                    rtol=1e-11, atol=1e-16)
    stress = ode_stresses(ref.y, opts.rate, p, rho)
    # BDF2 with a strain step 1e-5 against relaxation strains >= 1/Lambda = 1.3e-3: global error
    # ~ (Lambda d_eps)^2 / 12 ~ 5e-6; measured 7e-7 (Delta), 3e-7 (u*), 6e-9 (T_g). Relative to the maximum.
    for name, expected in (("u_xy", ref.y[0]), ("Delta", ref.y[1]), ("T_g", ref.y[2]),
                           ("P", stress["P"]), ("sigma_s", stress["sigma_s"])):
        err = np.max(np.abs(series[name] - expected)) / np.max(np.abs(expected))
        assert err < 1e-5, (name, err)


def test_hypoplastic_stress_strain_curve_is_rate_independent():
    """Rates 10x apart: sigma_s and P against eps_s agree to 1e-3 (measured ~1e-8) in the hypoplastic limit."""
    # T_alpha and gamma0 far below T_g (>= 1e-5 here), so alpha, alpha1 are saturated and h = 1.
    p = Parameters().replace(T_alpha=1e-11, gamma0=1e-9)
    rates = (0.2, 2.0)
    runs = [shear_of(shear.Options(rate=r, T0_fraction=0.1, strain=0.05, unload_strain=0.0,
                                   strain_step=5e-5, settle=False), p) for r in rates]
    grid = np.linspace(0.0, 0.05, 201)
    for name in ("sigma_s", "P"):
        a, b = (np.interp(grid, r["eps_s"], r[name]) for r in runs)
        # relative to the curve's maximum: at eps_s = 0 only the (rate-dependent, 1e-10 relative) viscous stress acts
        assert np.max(np.abs(a - b)) / np.max(np.abs(b)) < 1e-3, name
    # The rate-dependent stresses are negligible at the faster rate (closed forms at the critical state):
    v = el.shear_rate(rates[1])
    crit = th.critical_state(v, p.rho_ref, p)
    assert p.eta1 * crit.T_g * v / crit.sigma_s < 1e-6          # viscous eta_g v_s
    assert th.seismic_pressure(crit.T_g, p.rho_ref, p) / crit.P < 1e-6   # P_T
    # With the default T_alpha = gamma0/gamma1 = 1e-6, rates 1e-3 and 1e-2 /s lie at the
    # quasi-elastic crossover and the curves differ: the comparison above can fail.
    q = Parameters()
    slow = [shear_of(shear.Options(rate=r, T0_fraction=1.0, strain=0.005, unload_strain=0.0,
                                   strain_step=5e-5, settle=False), q) for r in (1e-3, 1e-2)]
    a, b = (np.interp(grid * 0.1, r["eps_s"], r["sigma_s"]) for r in slow)
    assert np.max(np.abs(a - b)) / np.max(np.abs(b)) > 1e-2


def test_critical_state_is_independent_of_the_initial_state():
    """Different Delta0, u*_0 and T_g0 all end in the same critical state (3b-3a), to 1e-6."""
    p = Parameters()
    rate = 0.5
    crit = th.critical_state(el.shear_rate(rate), p.rho_ref, p)
    ends = []
    for pressure, shear0, T0_fraction in ((1e4, 0.0, 0.01), (2e5, 1.5e-3, 3.0), (5e4, -1e-3, 0.1)):
        opts = shear.Options(rate=rate, pressure=pressure, shear0=shear0, T0_fraction=T0_fraction,
                             strain=0.01, unload_strain=0.0, strain_step=1e-4, settle=True)
        end = shear.final_state(shear_of(opts, p))
        errors = el.relative_errors(end, crit)
        assert max(errors.values()) < 1e-6, (pressure, shear0, errors)
        ends.append(end)
    for k in ("T_g", "u_s", "Delta", "P", "sigma_s"):
        values = [e[k] for e in ends]
        assert (max(values) - min(values)) / abs(values[0]) < 1e-6, k


def loop_residual(series: dict) -> float:
    """u*_xy after a load/unload cycle back to eps = 0, over its value at the reversal."""
    i_r = shear.first_reversal(series)
    return float(series["u_xy"][-1] / series["u_xy"][i_r])


def linear_loop_residual(Lambda: float, E: float) -> float:
    """The same ratio for ds/deps = +-(1-alpha) - Lambda s from s = 0 (constant T_g): -(1 - exp(-Lambda E))."""
    return -(1.0 - math.exp(-Lambda * E))


def test_quasi_elastic_cycle_retraces_the_path_and_hypoplastic_does_not():
    """Loading to eps = 1e-4 and back: the residual strain is Lambda-controlled, tiny at T_g ~ v_s^2."""
    p = Parameters()
    E = 1e-4
    ratios = {}
    for regime, rate in (("quasi-elastic", 1e-7), ("hypoplastic", 1.0)):
        v_s = el.shear_rate(rate)
        T = th.steady_temperature(v_s, 0.0, p.rho_ref, p)
        if regime == "quasi-elastic":
            assert p.gamma1 * T < 1e-5 * p.gamma0               # T_g = eta1 v_s^2/gamma0: deep in the regime
        opts = shear.Options(rate=rate, T0_fraction=1.0, strain=E, unload_strain=E, cycles=1, strain_step=E / 400,
                             settle=False)
        series = shear_of(opts, p)
        Lam = el.hypoplastic_Lambda(v_s, p.rho_ref, p)
        ratios[regime] = loop_residual(series)
        # BDF2 error in the loop ~ (Lambda d_eps)^2 <= 4e-8 relative, plus the BE restart at the
        # reversal; measured 5e-10 (quasi-elastic) and 3e-7 (hypoplastic)
        assert ratios[regime] == pytest.approx(linear_loop_residual(Lam, E), rel=1e-5), regime
        # the unloading stress retraces the loading stress to within the same fraction
        load = series["leg"] == shear.LOAD
        unload = series["leg"] == shear.UNLOAD
        unload[np.nonzero(load)[0][-1]] = True             # the unloading branch starts at the reversal
        back = np.interp(series["eps"][load], series["eps"][unload][::-1], -series["sigma_xy"][unload][::-1])
        gap = np.max(np.abs(back + series["sigma_xy"][load])) / np.max(series["sigma_s"])
        if regime == "quasi-elastic":
            assert gap < 1e-4
        else:
            assert gap > 1e-2
    assert abs(ratios["quasi-elastic"]) < 1e-4
    assert abs(ratios["hypoplastic"]) > 0.05


# ----- triaxial compression at constant lateral stress (mixed control, density evolving) -----

def triaxial_ode(opts, p: Parameters):
    """d/dt (s, Delta, T, rho) of axisymmetric compression, the lateral rate c from sigma_xx = target.

    u* = s B and v* = v_B B with B = (2zz - xx - yy)/sqrt 6; L = diag(c, c, -rate), so
    v_ll = 2c - rate and v_B = -sqrt(6)(c + rate)/3. sigma_xx (2c-2, 2c-2a with pi = P_Delta I -
    2 A sqrt(Delta) u*) is linear in c through eta_g v* and zeta_g v_ll, so for T_g > 0 the
    constraint gives c explicitly (an index-1 DAE). T_g: 2c-4 with the s_g = rho b T_g balance,
    rho b dT/dt = eta1 v_s^2 + zeta1 v_ll^2 - R(T) + rho^2 b'(rho) T v_ll.
    """
    r, target, sq6 = opts.rate, opts.lateral_stress, math.sqrt(6.0)

    def fac(rho, n):
        return ((p.rho_cp - rho) / (p.rho_cp - p.rho_ref)) ** n

    def lateral_rate(S, D, T, rho):
        a, a1 = th.alpha(T, rho, p), th.alpha1(T, rho, p)
        PD = th.elastic_pressure(D, abs(S), rho, p)
        elastic = (1 - a) * (PD + 2 * th.stiffness_A(rho, p) * math.sqrt(D) * S / sq6) \
            + th.seismic_pressure(T, rho, p) + a1 * PD * S / sq6
        eta, zeta = p.eta1 * fac(rho, p.n_eta1) * T, p.zeta1 * fac(rho, p.n_zeta1) * T
        return (elastic - target - eta * r / 3 + zeta * r) / (eta / 3 + 2 * zeta)

    def rhs(t, y):
        S, D, T, rho = y
        c = lateral_rate(S, D, T, rho)
        v_ll, v_B = 2 * c - r, -sq6 * (c + r) / 3
        a, a1 = th.alpha(T, rho, p), th.alpha1(T, rho, p)
        db = -p.a * p.b0 / p.rho_cp * (1 - rho / p.rho_cp) ** (p.a - 1)
        source = (p.eta1 * fac(rho, p.n_eta1) * v_B**2 + p.zeta1 * fac(rho, p.n_zeta1) * v_ll**2
                  - p.gamma0 * fac(rho, p.n_gamma0) * T - p.gamma1 * fac(rho, p.n_gamma1) * T**2
                  + rho**2 * db * T * v_ll)
        return [(1 - a) * v_B - th.lam(rho, p) * T * S,
                -(1 - a) * v_ll + a1 * S * v_B - th.lam1(rho, p) * T * D,
                source / (rho * th.b(rho, p)), -rho * v_ll]

    def stress_ratio(S, D, T, rho):
        """q/P = (sigma_zz - sigma_xx)/P with sigma_xx = target."""
        c = lateral_rate(S, D, T, rho)
        v_ll = 2 * c - r
        a, a1 = th.alpha(T, rho, p), th.alpha1(T, rho, p)
        PD = th.elastic_pressure(D, abs(S), rho, p)
        eta, zeta = p.eta1 * fac(rho, p.n_eta1) * T, p.zeta1 * fac(rho, p.n_zeta1) * T
        P_T = th.seismic_pressure(T, rho, p)
        u_zz, v_zz = 2 * S / sq6, -2 * (c + r) / 3                    # u*_zz, v*_zz
        sigma_zz = (1 - a) * (PD - 2 * th.stiffness_A(rho, p) * math.sqrt(D) * u_zz) + P_T \
            - a1 * PD * u_zz - eta * v_zz - zeta * v_ll
        P = (1 - a) * PD + P_T - zeta * v_ll
        return (sigma_zz - target) / P
    return rhs, stress_ratio


@pytest.mark.mpi
def test_triaxial_at_constant_lateral_stress_matches_independent_dae():
    """u*, Delta, T_g, eps_v and q/P against axial strain from scipy Radau of the same equations."""
    from gsh_dolfinx.scenes import triaxial
    p = Parameters()
    opts = triaxial.Options(rate=1.0, lateral_stress=5e4, density=1500.0, strain=0.01, strain_step=1e-5)
    hist = triaxial.triaxial_history(opts, p, None, quiet)
    s = hist["series"]
    y0 = [0.0, th.isotropic_compression(triaxial.initial_pressure(opts, p), opts.density, p),
          triaxial.initial_temperature(opts, p), opts.density]
    rhs, stress_ratio = triaxial_ode(opts, p)
    ref = solve_ivp(rhs, (0, s["t"][-1]), y0, method="Radau", t_eval=s["t"],
                    rtol=1e-9, atol=[1e-15, 1e-15, 1e-13, 1e-10])
    assert ref.status == 0
    # the control holds the lateral total stress to Newton's tolerance
    assert max(abs(s["sigma_xx"] / opts.lateral_stress - 1)) < 1e-7
    # BDF2 at d eps_a = 1e-5, first step BE, errors relative to the maximum: measured 1.5e-5 (u*),
    # 6e-6 (Delta), 2.4e-5 (q/P), 2.3e-5 (eps_v), 2e-7 (T_g)
    eps_v = np.log(ref.y[3] / opts.density)
    q_over_P = np.array([stress_ratio(*y) for y in ref.y.T])
    for name, mine, expected in (("u_B", s["u_B"], ref.y[0]), ("Delta", s["Delta"], ref.y[1]),
                                 ("q/P", s["q_over_P"], q_over_P),
                                 ("T_g", s["T_g"], ref.y[2]), ("eps_v", s["eps_v"], eps_v)):
        err = np.max(np.abs(mine - expected)) / np.max(np.abs(expected))
        assert err < 1e-4, (name, err)
    assert hist["snes_its_max"] <= 5


@pytest.mark.mpi
def test_triaxial_scene_writes_plot_fields_and_summary(tmp_path):
    """The triaxial scene's run() writes triaxial.png and the DG0 fields and holds the lateral stress."""
    from pathlib import Path
    from gsh_dolfinx.scenes import triaxial
    out = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))
    result = triaxial.run(triaxial.Options(strain=0.002, strain_step=5e-5), Parameters(), out, quiet)
    assert (out / "triaxial.png").exists()
    for name in el.OUTPUT_FIELDS:
        assert (out / f"{name}.xdmf").exists()
    assert result["lateral_stress_rel_error"] < 1e-7


# ----- Goldscheider rule: proportional strain paths give proportional stress paths -----

GOLDSCHEIDER_FIELDS = Fields(shear=("xx-yy", "2zz-xx-yy"), compression=True, temperature=True, density=True)
GOLDSCHEIDER_TERMS = el.SHEAR_TERMS | {"bulk_viscosity", "compression_heating"}


def proportional_path(p: Parameters, L: np.ndarray, pressure: float, shear0: tuple, t_end: float,
                      dt: float) -> dict:
    """The stress tensor along a constant velocity gradient L from an initial elastic state."""
    rate = np.sqrt(np.sum((0.5 * (L + L.T) - np.trace(L) / 3 * np.eye(3)) ** 2))
    T0 = th.steady_temperature(rate, 0.0, p.rho_ref, p)
    model = el.homogeneous_model(MPI.COMM_WORLD, p, lambda t: L, pressure, T0, shear0, "bdf2",
                                 fields=GOLDSCHEIDER_FIELDS, terms=GOLDSCHEIDER_TERMS)
    sigma = model.total_stress(model.state(model.w))
    probe = el.CellProbe(model, {f"s{i}": sigma[i, i] for i in range(3)} | {"rho": model.state(model.w).rho})
    stepper = el.time_stepper(model, "bdf2")
    rows = []
    stepper.run(t_end, dt, on_step=lambda t, step: rows.append(probe()))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def quasi_static_ratio(L: np.ndarray, rho: float, p: Parameters) -> float:
    """sigma_s/P of the stationary elastic strain of eq74 (from 2c-7xx, 2c-8) at density rho, T_g from 2c-4."""
    v_ll = np.trace(L)
    v_s = np.sqrt(np.sum((0.5 * (L + L.T) - v_ll / 3 * np.eye(3)) ** 2))
    fac = (p.rho_cp - rho) / (p.rho_cp - p.rho_ref)
    eta1, zeta1 = p.eta1 * fac**p.n_eta1, p.zeta1 * fac**p.n_zeta1
    g0, g1 = p.gamma0 * fac**p.n_gamma0, p.gamma1 * fac**p.n_gamma1
    db = -p.a * p.b0 / p.rho_cp * (1 - rho / p.rho_cp) ** (p.a - 1)
    # steady 2c-4 with compression heating: g1 T^2 + (g0 - rho^2 b' v_ll) T = eta1 v_s^2 + zeta1 v_ll^2
    lin = g0 - rho**2 * db * v_ll
    T = (-lin + math.sqrt(lin**2 + 4 * g1 * (eta1 * v_s**2 + zeta1 * v_ll**2))) / (2 * g1)
    a, a1 = th.alpha(T, rho, p), th.alpha1(T, rho, p)
    u_c = (1 - a) * v_s / (th.lam(rho, p) * T)
    Delta_c = (a1 * u_c * v_s - (1 - a) * v_ll) / (th.lam1(rho, p) * T)   # d_t Delta = 0 in 2c-7xx
    PD = th.elastic_pressure(Delta_c, u_c, rho, p)
    P = (1 - a) * PD + th.seismic_pressure(T, rho, p) - zeta1 * T * v_ll
    sigma_s = (1 - a) * th.elastic_shear_stress(Delta_c, u_c, rho, p) + a1 * PD * u_c + eta1 * T * v_s
    return sigma_s / P


def test_goldscheider_proportional_strain_paths_give_proportional_stress_paths():
    """Constant L with compaction from three initial stresses: one straight stress path, sigma*/sigma_s = -v*/v_s."""
    p = Parameters()
    L = np.diag([-1.0, 0.6, 0.3])                          # v_ll = -0.1: compaction, density rises
    vstar = 0.5 * (L + L.T) - np.trace(L) / 3 * np.eye(3)
    vstar /= np.sqrt(np.sum(vstar**2))
    runs = [proportional_path(p, L, P0, u0, t_end=0.1, dt=8e-5)
            for P0, u0 in ((1e4, (0.0, 0.0)), (1e5, (5e-4, -5e-4)), (3e4, (-1e-3, 0.0)))]
    ends = []
    for r in runs:
        sig = np.array([r["s0"], r["s1"], r["s2"]]).T               # principal stresses along the path
        P = sig.mean(axis=1)
        dev = sig - P[:, None]
        sigma_s = np.sqrt(np.sum(dev**2, axis=1))
        # the deviatoric stress points along -v* (compression positive) once u* has relaxed
        # (Lambda eps_s ~ 90, lambda1 T_g t ~ 27 relaxations): exact up to e^-27 and round-off
        assert np.max(np.abs(dev[-1] / sigma_s[-1] + np.diag(vstar))) < 1e-6
        late = slice(len(P) * 3 // 5, None)
        # the path is a straight line from the origin: sigma_s/P constant while P grows by > 5 %
        # (lag of u_c(rho(t)) behind its stationary value ~ d ln u_c/dt / (lambda T_g) ~ 3e-3)
        ratio = sigma_s[late] / P[late]
        assert P[-1] / P[late][0] > 1.05
        assert np.ptp(ratio) / ratio.mean() < 1e-2
        assert ratio[-1] == pytest.approx(quasi_static_ratio(L, r["rho"][-1], p), rel=1e-2)
        ends.append(sig[-1])
    # rho(t) is fixed by L alone, so all runs share one attractor: the same stress at the end
    for end in ends[1:]:
        assert np.max(np.abs(end - ends[0])) / np.abs(ends[0]).max() < 1e-6


@pytest.mark.slow
def test_transient_shear_converges_at_second_order():
    """BDF2 (BE start) against the Radau reference: the error falls like d_eps^2 when d_eps is halved."""
    p = Parameters()
    rho = p.rho_ref
    errors = []
    for step in (4e-5, 2e-5, 1e-5, 5e-6):
        opts = shear.Options(rate=1.0, pressure=2e4, shear0=2e-4, T0_fraction=0.01, strain=0.01,
                             unload_strain=0.0, strain_step=step, settle=False)
        series = shear_of(opts, p)
        y0 = [opts.shear0, th.isotropic_compression(opts.pressure, rho, p),
              opts.T0_fraction * th.steady_temperature(el.shear_rate(opts.rate), 0.0, rho, p)]
        ref = solve_ivp(shear_ode(opts.rate, p, rho), (0, series["t"][-1]), y0, method="Radau",
                        t_eval=series["t"], rtol=1e-12, atol=1e-17)
        errors.append(np.max(np.abs(series["u_xy"] - ref.y[0])) / np.max(np.abs(ref.y[0])))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # second order; the single BE start step contributes at the same order (local dt^2)
    assert np.all(orders > 1.8), (errors, orders)
