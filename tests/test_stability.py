"""Stiff and extreme cases: each compares the solver with a closed form of the theory or of the scheme.

Homogeneous samples: one (or a few) cells, the velocity gradient prescribed, so that
the local equations 2c-4, 2c-7xx and 2c-8 are integrated exactly as in any scene and
the exact solution of the ODE (or of the discrete recurrence) is known in closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx.mesh import create_unit_interval
from mpi4py import MPI

from gsh_dolfinx import material as mat
from gsh_dolfinx import theory as th
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.diagnostics import LimitCrossed, StateMonitor, check_density
from gsh_dolfinx.model import Fields, GSHModel, ModelSpec
from gsh_dolfinx.nonlinear import bound_temperature
from gsh_dolfinx.output import integral
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import stability
from gsh_dolfinx.timeint import StepFailure, TimeStepper, scheme
from gsh_dolfinx.validation import ParameterError

quiet_jit()
P = Parameters()
RHO = P.rho_ref
TAU = th.tau_T(RHO, P)                # rho b / gamma1: T_g relaxes at rate T_g/tau_T
LAM = th.lam(RHO, P)


def simple_shear(gamma_dot: float):
    L = np.zeros((3, 3))
    L[0, 1] = gamma_dot
    return lambda t: L


def model_of(fields, terms, integrator="be", cells=1, rho=RHO, Delta0=1e-4, T_a=0.0, T0=None,
             u0=0.0, L=None, comm=MPI.COMM_SELF, degree=1, shear0=None, free=False):
    """A GSHModel on the unit interval with the velocity gradient prescribed, and its stepper
    (free: plain Newton, so that T_g is not bounded even where the bound is the default)."""
    mesh = create_unit_interval(comm, cells)
    spec = ModelSpec(mesh=mesh, fields=fields, terms=frozenset(terms), params=P, rho0=rho,
                     Delta0=Delta0, T_a=T_a, T0=T0, degree=degree,
                     velocity_gradient=L or (lambda t: np.zeros((3, 3))),
                     shear0=shear0 or (lambda x: np.full(x.shape[1], u0)))
    s = scheme(integrator)
    m = GSHModel(spec, s.uses_old_flux, s.uses_history)
    m.initial_state()
    return m, TimeStepper(m, s, progress=False, solver_options={"snes_type": "newtonls"} if free else None)


def mean_of(expr, m):
    """Volume average of a UFL expression of the state (summed over ranks)."""
    volume = integral(ufl.as_ufl(1.0), m.mesh)()
    f = integral(expr, m.mesh)
    return lambda: f() / volume


def history(m, stepper, t_end, dt, *exprs):
    """Run and return [t, mean(expr)...] after every step, the initial state first."""
    fs = [mean_of(e, m) for e in exprs]
    rows = [[0.0] + [f() for f in fs]]
    stepper.run(t_end, dt, on_step=lambda t, k: rows.append([t] + [f() for f in fs]))
    return np.array(rows)


# ----- 1. stiff relaxation -----

def amplification(name: str, z: float, n: int) -> np.ndarray:
    """u_k/u_0 of u' = -k u under each scheme with z = k dt (BDF2 starts with one BE step)."""
    u = [1.0, 1.0 / (1.0 + z) if name != "cn" else (1 - z / 2) / (1 + z / 2)]
    for _ in range(n - 1):
        if name == "be":
            u.append(u[-1] / (1 + z))
        elif name == "cn":
            u.append(u[-1] * (1 - z / 2) / (1 + z / 2))
        else:                                  # (3/2 u2 - 2 u1 + 1/2 u0) = -z u2
            u.append((2 * u[-1] - 0.5 * u[-2]) / (1.5 + z))
    return np.array(u)


@pytest.mark.parametrize("name", ["be", "cn", "bdf2"])
def test_stiff_shear_relaxation_follows_each_schemes_amplification(name):
    """u*' = -lambda T_g u* at held T_g, lambda T_g dt from 1e-3 to 1e6: the computed sequence is the
    scheme's own recurrence to round-off; BE decays monotonically, CN rings with |R| -> 1."""
    m, stepper = model_of(Fields(shear=("xy",)), {"shear_relaxation"}, name, T_a=1.0, u0=1e-3)
    s = ufl.split(m.w)[m.block("strain")]
    dt, n = 1e-3, 6
    for z in (1e-3, 1.0, 1e3, 1e6):
        m.T_held.value = z / (LAM * dt)
        m.initial_state()
        stepper.reset()
        stepper.solver.invalidate_jacobian()
        u = history(m, stepper, n * dt, dt, s)[:, 1] / 1e-3
        expected = amplification(name, z, n)
        # one LU solve per step of a system with condition ~ 1 + z: round-off 1e-16 (1 + z)
        assert np.allclose(u, expected, rtol=1e-9, atol=1e-15 * (1 + z)), (z, u, expected)
        if name == "be":
            assert np.all(u >= 0) and np.all(np.diff(u) <= 0)        # monotone, no overshoot
        if name == "cn" and z >= 1e3:
            assert np.all(np.sign(u[1:]) == [(-1) ** k for k in range(1, n + 1)])   # ringing
            assert abs(u[-1]) > 0.97                                  # and hardly damped


def be_relaxation(T0: float, u0: float, dt: float, n: int):
    """The BE recurrence of T_g and u* at rest, T_a = 0, solved by hand (positive root of a quadratic),
    and the bound on T_g's error left by Newton's stopping test |F(T)| <= 1e-10 |F(T_n)|."""
    rb, g0, g1 = RHO * th.b(RHO, P), P.gamma0, P.gamma1
    T, u, tol = [T0], [u0], [0.0]
    for _ in range(n):     # F(T) = rb (T - T_n)/dt + g0 T + g1 T^2 = 0, F(T_n) = g0 T_n + g1 T_n^2
        a, b_, c = g1, rb / dt + g0, -rb * T[-1] / dt
        F_n = g0 * T[-1] + g1 * T[-1] ** 2
        T.append(2 * -c / (b_ + math.sqrt(b_ * b_ - 4 * a * c)))
        u.append(u[-1] / (1 + LAM * T[-1] * dt))
        tol.append(1e-10 * F_n / (b_ + 2 * g1 * T[-1]))     # |F| / F'(T), F convex increasing
    return np.array(T), np.array(u), np.array(tol)


def test_stiff_temperature_relaxation_with_backward_euler_is_its_recurrence_for_dt_up_to_1e6_tau():
    """T_g relaxation (nonlinear) coupled to u*: BE gives its discrete closed form for dt/tau_T from
    1e-2 to 1e6, monotone and positive, with Newton converging each step."""
    m, stepper = model_of(Fields(shear=("xy",), temperature=True), {"shear_relaxation"}, "be",
                          T0=1.0, u0=1e-3)
    bound_temperature(stepper.solver, m)
    st = m.state(m.w)
    for ratio in (1e-2, 1.0, 1e2, 1e6):
        dt = ratio * TAU
        m.initial_state()
        stepper.reset()
        h = history(m, stepper, 5 * dt, dt, st.T, st.shear[0])
        T, u, tol = be_relaxation(1.0, 1e-3, dt, 5)
        # Newton's error bound per step, x 2 for the u* block in the residual norm; BE contracts
        # (dT_(n+1)/dT_n = (rho b/dt)/F' <= 1), so the step errors add up at most
        T_tol = np.cumsum(2 * tol)
        assert np.all(np.abs(h[:, 1] - T) <= T_tol + 1e-14 * T), (ratio, h[:, 1], T, T_tol)
        # u*'s own block is converged to |F|/(1/dt + lambda T) with the same |F| <= 1e-10 |F(T_n)|;
        # u_(n+1) = u_n/(1 + lambda T dt) adds T's relative error times lambda T dt/(1 + lambda T dt) <= 1
        F_n = 1e-10 * (P.gamma0 * T[:-1] + P.gamma1 * T[:-1] ** 2)
        u_rel = np.cumsum(2 * F_n / (1 / dt + LAM * T[1:]) / u[1:] + T_tol[1:] / T[1:])
        assert np.all(np.abs(h[1:, 2] - u[1:]) <= (u_rel + 1e-14) * u[1:]), (ratio, h[:, 2], u, u_rel)
        assert np.all(np.diff(h[:, 1]) < 0) and np.all(h[:, 1] > 0)
        assert stepper.stats.rejected == 0


@pytest.mark.parametrize("name, order", [("be", 1), ("bdf2", 2)])
def test_relaxation_converges_at_the_schemes_order_to_the_closed_form(name, order):
    """Error at t = 5 tau_T against the exact logistic decay of T_g (and u*) halves (quarters)."""
    m, stepper = model_of(Fields(shear=("xy",), temperature=True), {"shear_relaxation"}, name,
                          T0=1.0, u0=1e-3)
    st = m.state(m.w)
    errors = []
    for dt in (TAU / 20, TAU / 40, TAU / 80):
        m.initial_state()
        stepper.reset()
        h = history(m, stepper, 5 * TAU, dt, st.T)
        T_exact, _ = stability.relaxation_closed_form(h[:, 0], 1.0, 1e-3, 0.0, RHO, P)
        errors.append(np.max(np.abs(h[:, 1] - T_exact)))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # nearly asymptotic (BDF2 starts with a BE step): the observed order is within 0.25 of the
    # scheme's and approaches it
    assert np.all(np.abs(rates - order) < 0.25) and abs(rates[-1] - order) <= abs(rates[0] - order), \
        (errors, rates)


@pytest.mark.parametrize("name", ["bdf2", "cn"])
def test_temperature_bound_keeps_T_g_nonnegative_where_bdf2_undershoots_and_cn_has_no_root(name):
    """dt = 1e3 tau_T: without the bound BDF2 gives T_g < 0 (or fails) and CN has no real root
    (Newton fails); with the bound T_g stays >= 0 and reaches exactly 0 (the VI solution), and u*
    then follows each scheme's recurrence without relaxation, across zero."""
    fields, terms = Fields(shear=("xy",), temperature=True), {"shear_relaxation"}
    m, stepper = model_of(fields, terms, name, T0=1.0, u0=1e-3, free=True)
    assert not bound_temperature(stepper.solver, m)
    st = m.state(m.w)
    dt = 1e3 * TAU
    if name == "cn":
        with pytest.raises(StepFailure):          # discriminant of CN's quadratic < 0 for dt > 2.4 tau/T
            history(m, stepper, 4 * dt, dt, st.T)
    else:
        try:
            h = history(m, stepper, 4 * dt, dt, st.T)
            assert h[:, 1].min() < 0.0
        except StepFailure:
            pass
    m2, stepper2 = model_of(fields, terms, name, T0=1.0, u0=1e-3)
    assert bound_temperature(stepper2.solver, m2)
    st2 = m2.state(m2.w)
    h = history(m2, stepper2, 4 * dt, dt, st2.T, st2.shear[0])
    assert np.all(np.isfinite(h)) and h[:, 1].min() >= 0.0
    assert h[-1, 1] == 0.0          # the bound is active: the elastic limit exactly
    # where T_g = 0 the strain no longer relaxes and the scheme's own history shows (the overshoot):
    u = h[:, 2]
    if name == "bdf2":              # step 2 with T_g = 0: (3/2 u2 - 2 u1 + 1/2 u0)/dt = 0
        assert h[2, 1] == 0.0 and u[2] == pytest.approx((2 * u[1] - 0.5 * u[0]) / 1.5, rel=1e-9)
    else:                           # step 1 with T_g = 0: u1 = u0 (1 - lambda T0 dt/2)
        assert h[1, 1] == 0.0 and u[1] == pytest.approx(u[0] * (1 - LAM * 1.0 * dt / 2), rel=1e-9)
    assert u.min() < 0.0            # u* carried across zero: neither scheme is safe here


def test_default_integrator_of_the_stability_scene_is_safe_at_dt_1e3_tau(tmp_path):
    """The scene's defaults (BE, T_g bound on) at dt = 1e3 tau_T: T_g falls monotonically and stays
    >= 0, u* never changes sign (BDF2 and CN both carry it across zero here, see the test above
    and demos/stability/stiff_relaxation.py), and the scene writes its plot and fields."""
    opts = stability.Options(dt=1e3 * TAU, t_end=1e4 * TAU)
    assert opts.integrator == "be" and opts.bound_T
    result = stability.run(opts, P, tmp_path, log=lambda *a: None)
    assert result["T_monotone"] and result["T_min"] >= 0.0 and result["u_sign_changes"] == 0
    assert result["T_bound"] and result["rejected"] == 0
    assert (tmp_path / "stability.png").exists() and (tmp_path / "T_g.xdmf").exists()


# ----- 2. T_g -> 0 and T_g = 0 exactly -----

def test_T_g_zero_exactly_stays_zero_and_heating_from_zero_reaches_2c_6():
    """At rest from T_g = 0: T_g stays exactly 0, no NaN. Sheared from T_g = 0 (the elastic limit):
    T_g grows monotonically to the steady root of gamma1 T^2 + gamma0 T = eta1 v_s^2 (2c-6)."""
    fields, terms = Fields(shear=("xy",), temperature=True), {"shear_relaxation", "viscosity", "softening"}
    m, stepper = model_of(fields, terms, "be", T0=0.0, u0=1e-4)
    bound_temperature(stepper.solver, m)
    h = history(m, stepper, 10 * TAU, TAU, m.state(m.w).T)
    assert np.all(h[:, 1] == 0.0)
    gamma_dot = 1.0
    m, stepper = model_of(fields, terms, "be", T0=0.0, u0=1e-4, L=simple_shear(gamma_dot))
    bound_temperature(stepper.solver, m)
    T_ss = th.steady_temperature(gamma_dot / math.sqrt(2), 0.0, RHO, P)
    # T_g relaxes at rate ~ 2 T_ss/tau_T near the steady state: 40 tau_T/T_ss leaves e^-80
    h = history(m, stepper, 40 * TAU / T_ss, 0.5 * TAU / T_ss, m.state(m.w).T)
    assert np.all(np.isfinite(h)) and np.all(np.diff(h[:, 1]) >= 0)
    assert h[-1, 1] == pytest.approx(T_ss, rel=1e-8)


@pytest.mark.parametrize("bounded", [False, True])
def test_degenerate_diffusion_into_cold_grains_keeps_T_g_nonnegative(bounded):
    """div(kappa1 T_g grad T_g) spreading into T_g = 0 (the porous-medium front) on P1: plain Newton
    undershoots below zero ahead of the front (Galerkin P1 is not monotone); with the bound T_g >= 0
    everywhere, finite, and heat has moved into the cold half."""
    m, stepper = model_of(Fields(temperature=True), {"heat_diffusion"}, "be", cells=40, degree=1, T0=0.0,
                          free=not bounded)
    V, dofs = m.W.sub(m.block("T")).collapse()
    x = V.tabulate_dof_coordinates()[:, 0]
    m.w.x.array[dofs] = np.where(x < 0.5, 1e-2, 0.0)
    m.w1.x.array[:] = m.w.x.array
    m.w2.x.array[:] = m.w.x.array
    assert bound_temperature(stepper.solver, m) == bounded
    T = ufl.split(m.w)[m.block("T")]
    xs = ufl.SpatialCoordinate(m.mesh)[0]
    cold = integral(ufl.conditional(ufl.gt(xs, 0.5), T, 0.0), m.mesh)
    lowest = []
    # diffusivity kappa1 T/(rho b) ~ 1.5e-5/1.5 = 1e-5 m^2/s at T = 1e-2: a front of ~0.03 m in 0.1 s
    stepper.run(0.1, 2e-3, on_step=lambda t, k: lowest.append(m.w.x.array[dofs].min()))
    assert np.all(np.isfinite(m.w.x.array)) and cold() > 0.0
    if bounded:
        assert min(lowest) >= 0.0
    else:                           # measured -1.4e-4, 1.4 % of the hot T_g
        assert min(lowest) < -1e-3 * 1e-2


# ----- 3. density extremes -----

def test_density_range_is_checked_against_closed_packing_and_rho_bar():
    """rho >= rho_cp and rho <= rho_bar are rejected with one line naming the range; rho < rho_lp warns."""
    for rho in (P.rho_cp, P.rho_cp * 1.01, P.rho_bar, P.rho_bar - 1.0, float("nan")):
        with pytest.raises(ParameterError) as err:
            check_density(rho, P, "density")
        msg = str(err.value)
        assert "\n" not in msg and "'density'" in msg and f"{P.rho_cp:.6g}" in msg and f"{P.rho_bar:.6g}" in msg
    warning = check_density(0.5 * (P.rho_bar + P.rho_lp), P)
    assert warning and "no stable elastic state" in warning
    assert check_density(P.rho_ref, P) is None
    assert check_density(P.rho_cp * (1 - 1e-8), P) is None


def test_near_close_packing_the_run_is_finite_and_matches_2c_6_and_2b_5():
    """1 - rho/rho_cp = 1e-8: B, P_T, gamma1, eta1 diverge and b, lambda vanish, yet the sheared
    sample reaches the steady T_g of 2c-6 at that density, with P_T of 2b-5, all finite."""
    rho = P.rho_cp * (1 - 1e-8)
    terms = {"shear_relaxation", "viscosity", "softening", "seismic_pressure", "compression_relaxation"}
    m, stepper = model_of(Fields(shear=("xy",), compression=True, temperature=True), terms, "be",
                          rho=rho, T0=0.0, Delta0=1e-4, L=simple_shear(1.0))
    bound_temperature(stepper.solver, m)
    st = m.state(m.w)
    T_ss = th.steady_temperature(1 / math.sqrt(2), 0.0, rho, P)
    tau = th.tau_T(rho, P)
    h = history(m, stepper, 40 * tau / T_ss, 0.5 * tau / T_ss, st.T, mat.seismic_pressure(st.rho, st.T, P),
                mat.elastic_pressure(st.u, st.rho, P))
    assert np.all(np.isfinite(h))
    assert h[-1, 1] == pytest.approx(T_ss, rel=1e-8)
    # P_T from the UFL energy (by differentiation) against the closed form 2b-5: both hold
    # 1 - rho/rho_cp = 1e-8, computed with a relative round-off of 1e-16/1e-8 = 1e-8
    assert h[-1, 2] == pytest.approx(th.seismic_pressure(h[-1, 1], rho, P), rel=5e-8)


# ----- 4. loss of contact -----

def test_extension_through_loss_of_contact_is_finite_and_reported_when_Delta_crosses_zero():
    """Uniaxial extension at T_g = 0: Delta = Delta0 - v_ll t (2c-7xx); the monitor reports the
    first step with Delta <= 0 at the cell midpoint; the stress there is finite and tiny."""
    rate, Delta0, dt = 0.1, 1.05e-4, 1e-4       # Delta = 0 between two steps
    L = np.diag([rate, 0.0, 0.0])
    m, stepper = model_of(Fields(shear=("xy",), compression=True), set(), "be", Delta0=Delta0,
                          u0=2e-5, L=lambda t: L)
    monitor = StateMonitor(m, log=lambda s: None)
    st = m.state(m.w)
    h = history(m, stepper, 2 * Delta0 / rate, dt, st.Delta, mat.elastic_pressure(st.u, st.rho, P),
                mat.elastic_shear_stress(st.u, st.rho, P))
    # re-run with the monitor watching each step
    m.initial_state()
    stepper.reset()
    stepper.run(2 * Delta0 / rate, dt, on_step=lambda t, k: monitor.check(t))
    assert np.allclose(h[:, 1], Delta0 - rate * h[:, 0], rtol=0, atol=1e-15)
    assert np.all(np.isfinite(h))
    tension = h[:, 1] < 0
    # regularised energy: P and pi_s vanish like B delta^2 ... in tension (delta = 1e-12): below 1e-3 Pa
    assert np.all(np.abs(h[tension, 2]) < 1e-3) and np.all(np.abs(h[tension, 3]) < 1e-3)
    first = [c for c in monitor.crossings if c.kind.startswith("loss of contact")]
    t_c = math.ceil(Delta0 / rate / dt - 1e-9) * dt
    assert len(first) == 1 and first[0].time == pytest.approx(t_c, rel=1e-9)
    assert first[0].places == [[0.5, 0.0, 0.0]]


@pytest.mark.mpi
def test_bar_pulled_apart_loses_contact_at_the_pulled_end_without_nan():
    """A bar (v_x and Delta solved, P2/DG1) pulled at x = 1 faster than its tensile wave can carry
    (V > c_p Delta0): Delta <= 0 first appears in the cell at the pulled end, within the time h/c_p
    the front takes to cross it, and is reported there;
    Newton converges every step; int Delta dx = Delta0 - V t holds exactly (2c-7xx integrated with the
    test function 1 of DG1: d/dt int Delta = -[v]_0^1) through the loss of contact."""
    import geometry
    from gsh_dolfinx.model import VelocityBC
    cells, V = 40, 0.1
    mesh, _, facets = geometry.interval(MPI.COMM_WORLD, 1.0, cells)
    Delta0 = th.isotropic_compression(1e4, RHO, P)
    c_p = math.sqrt(1.5 * th.stiffness_B(RHO, P) * math.sqrt(Delta0) / RHO)   # d P/d Delta = 1.5 B sqrt(Delta)
    assert V / c_p > Delta0          # the jump V/c_p in Delta at the end exceeds the prestress
    spec = ModelSpec(mesh=mesh, facet_tags=facets, fields=Fields(velocity=("x",), compression=True),
                     terms=frozenset(), params=P, rho0=RHO, Delta0=Delta0, T_a=0.0, degree=2,
                     velocity_bcs=[VelocityBC("x", geometry.BOUNDARY["left"]),
                                   VelocityBC("x", geometry.BOUNDARY["right"], lambda t: V)])
    s = scheme("be")
    m = GSHModel(spec, s.uses_old_flux, s.uses_history)
    m.initial_state()
    stepper = TimeStepper(m, s, progress=False)
    monitor = StateMonitor(m, hessian=False, log=lambda s: None)
    total = integral(m.state(m.w).Delta, mesh)
    rows = []

    def watch(t, k):
        monitor.check(t)                 # raises LimitCrossed on NaN or Inf
        rows.append((t, total()))
    dt = 0.25 / cells / c_p
    stepper.run(1.0 / c_p, dt, on_step=watch)
    r = np.array(rows)
    assert stepper.stats.rejected == 0
    assert np.max(np.abs(r[:, 1] - (Delta0 - V * r[:, 0]))) < 1e-15
    first = monitor.crossings[0]
    # BE smears the jump over a cell: contact is lost in the end cell before the front has crossed it
    assert first.kind.startswith("loss of contact") and first.time <= (1.0 / cells) / c_p
    assert np.allclose(first.places[0], [1 - 0.5 / cells, 0, 0])


# ----- 5. Coulomb yield -----

@pytest.mark.mpi
def test_yield_crossing_is_reported_with_time_and_place_and_stops_on_request():
    """Simple shear at T_g = 0 from u*_xy = s0 (1 + x): u_s = s0 (1 + x) + v_s t reaches
    sqrt(2B/A) Delta0 first in the last cell; the monitor reports that step and its midpoint, the
    Hessian criterion and the strain criterion agree, and on_yield = stop raises LimitCrossed."""
    gamma_dot, Delta0, s0, dt, cells = 1.0, 1e-3, 5e-4, 1e-5, 4
    kw = dict(Delta0=Delta0, cells=cells, comm=MPI.COMM_WORLD, L=simple_shear(gamma_dot),
              shear0=lambda x: s0 * (1 + x[0]))
    m, stepper = model_of(Fields(shear=("xy",)), {"shear_relaxation"}, "be", **kw)
    x_last = 1 - 0.5 / cells
    t_y = stability.yield_time(s0 * (1 + x_last), gamma_dot / math.sqrt(2), Delta0, 0.0, RHO, P)
    t_first = math.ceil(t_y / dt) * dt       # the first step past the yield
    hess = StateMonitor(m, log=lambda s: None)
    strain = StateMonitor(m, hessian=False, log=lambda s: None)
    stepper.run(t_first + 20 * dt, dt, on_step=lambda t, k: (hess.check(t), strain.check(t)))
    for mon in (hess, strain):
        (c,) = mon.crossings
        assert c.time == pytest.approx(t_first, rel=1e-9) and c.cells == 1
        assert np.allclose(c.places[0], [x_last, 0, 0])
    ratio = hess.indicators[1].function.x.array       # pi_s/P_Delta / sqrt(2A/B): 1 at the yield
    assert np.all(ratio <= 1 + 1e-12)
    m.initial_state()
    stepper.reset()
    stop = StateMonitor(m, on_yield="stop", log=lambda s: None)
    with pytest.raises(LimitCrossed, match=r"Coulomb yield.* t = .*x = \(0\.875"):
        stepper.run(1.0, dt, on_step=lambda t, k: stop.check(t))
    assert stepper.t == pytest.approx(t_first, rel=1e-9)


# ----- 6. very large and very small time steps -----

def test_tiny_time_steps_of_1e_9_s_are_accurate_to_first_order():
    """u*' = -k u* with k = 1e3 /s and dt = 1e-9 s (z = 1e-6): after 1000 BE steps u equals
    (1 + z)^-1000 to round-off and exp(-k t) to the BE error N z^2/2 = 5e-10."""
    m, stepper = model_of(Fields(shear=("xy",)), {"shear_relaxation"}, "be", T_a=1e3 / LAM, u0=1e-3)
    s = ufl.split(m.w)[m.block("strain")]
    h = history(m, stepper, 1e-6, 1e-9, s)
    u = h[-1, 1] / 1e-3
    assert len(h) == 1001
    assert u == pytest.approx((1 + 1e-6) ** -1000, rel=1e-12)
    assert abs(u / math.exp(-1e-3) - 1) == pytest.approx(1000 * 0.5e-12, rel=1e-2)


def test_wave_steps_100_and_200_times_the_cfl_limit_are_stable_and_second_order():
    """Telegraph mode q = pi on 2000 P1 cells, BDF2 at dt = 100 and 200 h/c: the measured complex
    frequency converges to the dispersion relation at second order."""
    from gsh_dolfinx.scenes import telegraph
    errors = []
    for steps in (40.0, 20.0):                   # dt = 2 pi/(steps |omega|) = 100, 200 h/c (see below)
        o = telegraph.Options(cells=2000, degree=1, temperatures="1e-3", modes="1", pulse=False,
                              steps_per_period=steps, periods=2.0, integrator="bdf2")
        (r,) = telegraph.measure_modes(o, P, log=lambda *a: None, comm=MPI.COMM_SELF)
        cfl = (1.0 / o.cells) / r["c"]
        assert r["dt"] / cfl == pytest.approx(2 * math.pi * o.cells / (steps * math.pi), rel=0.01)
        errors.append(r["rel_error"])
    assert errors[0] < 0.1
    # order 2 within 0.3 (the spatial error of P1 at h = 5e-4 is (qh)^2/24 ~ 1e-7, far below)
    assert abs(math.log2(errors[1] / errors[0]) - 2) < 0.3, errors


# ----- 8. rapid flow -----

def test_rapid_flow_reaches_the_critical_state_with_seismic_pressure_and_viscosity_dominating():
    """Simple shear at gamma_dot = 1e5 /s from T_g = 0: the steady state is theory.critical_state
    (2c-2, 2c-2a, 3b-3a); P_T is most of P and eta_g v_s most of sigma_s; Newton converges every
    step although lambda T_g dt ~ 50."""
    gamma_dot = 1e5
    v_s = gamma_dot / math.sqrt(2)
    cs = th.critical_state(v_s, RHO, P)
    P_T = th.seismic_pressure(cs.T_g, RHO, P)
    assert P_T / cs.P > 0.5 and P.eta1 * cs.T_g * v_s / cs.sigma_s > 0.5   # the rapid regime
    terms = {"softening", "dilatancy", "shear_relaxation", "compression_relaxation", "viscosity",
             "seismic_pressure"}
    m, stepper = model_of(Fields(shear=("xy",), compression=True, temperature=True), terms, "be",
                          T0=0.0, Delta0=1e-4, L=simple_shear(gamma_dot))
    bound_temperature(stepper.solver, m)
    st = m.state(m.w)
    sigma = m.total_stress(st)
    dev = sigma - ufl.tr(sigma) / 3 * ufl.Identity(3)
    h = history(m, stepper, 1e-4, 1e-6, st.T, ufl.tr(sigma) / 3, ufl.sqrt(ufl.inner(dev, dev)))
    assert np.all(np.isfinite(h))
    assert stepper.stats.rejected == 0 and max(stepper.stats.snes_its_per_step) <= 25
    # after 100 steps of 1e-6 s, many relaxation times: the steady state to Newton's tolerance
    assert h[-1, 1] == pytest.approx(cs.T_g, rel=1e-6)
    assert h[-1, 2] == pytest.approx(cs.P, rel=1e-6)
    assert h[-1, 3] == pytest.approx(cs.sigma_s, rel=1e-6)


# ----- 7. Newton failure, seen from the command line -----

def test_newton_failure_stops_cleanly_with_the_last_good_state_and_a_message(tmp_path):
    """CN at dt = 1e3 tau_T without the T_g bound: its quadratic for T_g has no real root for
    dt > (1 + sqrt 2) tau_T/T_g, so Newton fails at t = 0 however often the step is halved (8 times,
    down to 3.9e-3 s); the CLI exits 1 with one line saying where and why, summary.json says
    'failed' with that message, and the fields hold the last good (initial) state."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    import h5py
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.run([sys.executable, "-m", "gsh_dolfinx", "run", "stability", "--set", "integrator=cn",
                           "--set", f"dt={1e3 * TAU}", "--set", "t_end=10", "--set", "bound_T=false",
                           "--set", "T0=1", "--out", str(out)], env=env, capture_output=True, text=True,
                          timeout=600)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("gsh: run stopped: time step failed at t = 0 s: Newton did not converge")
    assert "9 attempts" in lines[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["message"] in lines[0]
    with h5py.File(out / "T_g.h5") as h5:
        steps = h5["Function/T_g"]
        (last,) = [steps[k][...] for k in steps]          # one write: the state at t = 0
    assert np.all(last == 1.0)


def test_yield_stop_from_the_command_line_on_a_mesh_file_writes_the_indicator(tmp_path):
    """`gsh run stability --set case=yield --set on_yield=stop --set mesh=bar.msh`: the run stops at
    the first step past t_y = sqrt(2B/A) Delta0/v_s (2b-3 with u_s = v_s t at T_g = 0), exit 1, one
    line; hessian_min_eig in the output is negative at that time and positive before."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    import gmsh
    import h5py
    msh = tmp_path / "bar.msh"
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("bar")
    a, b = gmsh.model.geo.addPoint(0, 0, 0), gmsh.model.geo.addPoint(1, 0, 0)
    line = gmsh.model.geo.addLine(a, b)
    gmsh.model.geo.mesh.setTransfiniteCurve(line, 4)
    gmsh.model.geo.synchronize()
    gmsh.model.addPhysicalGroup(1, [line], 1)
    gmsh.model.mesh.generate(1)
    gmsh.write(str(msh))
    gmsh.model.remove()
    out, dt, gamma_dot = tmp_path / "run", 1e-3, 0.1
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.run([sys.executable, "-m", "gsh_dolfinx", "run", "stability", "--set", "case=yield",
                           "--set", "on_yield=stop", "--set", f"mesh={msh}", "--set", f"dt={dt}",
                           "--set", f"shear_rate={gamma_dot}", "--set", "pressure=1e4", "--set", "t_end=1",
                           "--out", str(out)], env=env, capture_output=True, text=True, timeout=600)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    Delta0 = th.isotropic_compression(1e4, RHO, P)
    t_first = math.ceil(stability.yield_time(0.0, gamma_dot / math.sqrt(2), Delta0, 0.0, RHO, P) / dt) * dt
    assert f"t = {t_first:.6g} s in 3 cell(s)" in lines[0] and "on_yield = stop" in lines[0]
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    with h5py.File(out / "hessian_min_eig.h5") as h5:
        steps = h5["Function/hessian_min_eig"]
        by_time = sorted((float(k.replace("_", ".")), steps[k][...].ravel()) for k in steps)
    assert by_time[-1][0] == pytest.approx(t_first) and np.all(by_time[-1][1] < 0)
    assert all(np.all(v > 0) for t, v in by_time[:-1])
