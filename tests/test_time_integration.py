"""Temporal accuracy of BE, CN and BDF2 against closed forms.

1. A homogeneous stiff relaxation on one cell (u*_xy in DG0, prescribed velocity gradient
   zero, T_g = T_a held): d_t u* = -lambda T_a u*, exactly exponential. The discrete
   solution must equal the scheme's own amplification factor to round-off, and its error
   against exp(-lambda T_a t) must fall as dt^p.
2. The telegraph model (v_y in P2, u*_xy in DG1): started from a discrete eigenmode of
   M d_t y = K y (assembled from the model, see test_convergence), the state after N
   steps equals Re(a_N v) with a_N the scheme's amplification of mu dt, and its error
   against the semi-discrete solution Re(exp(mu t) v) falls as dt^p.
3. At T_g = 0 the wave is undamped: Crank-Nicolson keeps the discrete energy
   int rho v^2/2 + int (w_Delta(u) - w_Delta(u_0)) to round-off (the implicit midpoint
   rule conserves quadratic invariants of linear systems); BE and BDF2 lose it by the
   modulus of their amplification factors, |z|^(2N).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import ufl
from dolfinx import mesh as dmesh
from mpi4py import MPI

from gsh_dolfinx import material as mat
from gsh_dolfinx import theory as th
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.model import Fields, GSHModel, ModelSpec
from gsh_dolfinx.output import integral
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.timeint import TimeStepper, scheme

from test_convergence import DELTA0, linear_matrices, telegraph_model

quiet_jit()
P = Parameters()
ORDER = {"be": 1, "cn": 2, "bdf2": 2}


def amplification(name: str, z: complex, n_steps: int) -> complex:
    """a_N of y' = mu y with z = mu dt: BE, CN, or BDF2 started by one BE step."""
    if name == "be":
        return (1 / (1 - z)) ** n_steps
    if name == "cn":
        return ((1 + z / 2) / (1 - z / 2)) ** n_steps
    a_prev, a = 1.0 + 0j, 1 / (1 - z)
    for _ in range(n_steps - 1):          # (3/2 - z) a_(n+1) = 2 a_n - a_(n-1)/2
        a_prev, a = a, (2 * a - a_prev / 2) / (1.5 - z)
    return a


def observed_orders(errors: list[float]) -> np.ndarray:
    """log2 of successive error ratios under dt halving."""
    e = np.array(errors)
    return np.log2(e[:-1] / e[1:])


# ----- 1. one-cell stiff relaxation -----

def relaxation_model(name: str, T_a: float, u0: float) -> GSHModel:
    """One DG0 cell: u*_xy relaxing at rate lambda T_a, no velocity."""
    mesh = dmesh.create_interval(MPI.COMM_SELF, 1, [0.0, 1.0])
    spec = ModelSpec(mesh=mesh, fields=Fields(shear=("xy",)), terms=frozenset({"shear_relaxation"}),
                     params=P, rho0=P.rho_ref, Delta0=DELTA0, T_a=T_a, degree=1,
                     shear0=lambda x: np.full(x.shape[1], u0),
                     velocity_gradient=lambda t: np.zeros((3, 3)))
    s = scheme(name)
    return GSHModel(spec, s.uses_old_flux, s.uses_history)


@pytest.mark.parametrize("name", ["be", "cn", "bdf2"])
def test_stiff_relaxation_order(name):
    """Error at t = 1/(lambda T_a) under dt halving: order 1 (BE), 2 (CN, BDF2)."""
    T_a, u0 = 1e-3, 1e-3
    rate = th.lam(P.rho_ref, P) * T_a
    t_end = 1.0 / rate
    model = relaxation_model(name, T_a, u0)
    stepper = TimeStepper(model, scheme(name), progress=False)
    errors = []
    for n in (10, 20, 40, 80):
        model.initial_state()
        stepper.reset()
        stepper.run(t_end, t_end / n)
        assert stepper.stats.steps == n
        u = model.w1.x.array[0]
        # the discrete solution is the scheme's amplification factor applied n times, to
        # round-off (a linear scalar recursion, one LU solve per step)
        assert u == pytest.approx(u0 * amplification(name, -rate * t_end / n, n).real, rel=1e-12)
        errors.append(abs(u - u0 * np.exp(-1.0)) / (u0 * np.exp(-1.0)))
    orders = observed_orders(errors)
    # err = C dt^p (1 + O(lambda T_a dt)) with lambda T_a dt <= 0.1 here, so log2 of the ratios
    # is within ~0.1 of p already at the coarsest pair (measured: BE 0.97, BDF2 2.07 there).
    assert np.all(np.abs(orders - ORDER[name]) < 0.15), orders


@pytest.mark.parametrize("name", ["be", "bdf2", "cn"])
def test_stiff_limit_damping(name):
    """lambda T_a dt = 1000: BE and BDF2 (L-stable) damp the mode, CN keeps it as (-1)^n."""
    T_a, u0 = 1e-3, 1e-3
    z = -1000.0
    rate = th.lam(P.rho_ref, P) * T_a
    model = relaxation_model(name, T_a, u0)
    stepper = TimeStepper(model, scheme(name), progress=False)
    model.initial_state()
    stepper.run(5 * 1000 / rate, 1000 / rate)
    u = model.w1.x.array[0]
    assert u == pytest.approx(u0 * amplification(name, z, 5).real, rel=1e-12)
    if name == "cn":      # |(1 + z/2)/(1 - z/2)| = 0.996: barely damped, sign alternating
        assert u / u0 < -0.9
    else:                 # BE: 1001^-5; BDF2: 1/1001 then roots |z| = (2 (1.5 - z))^-1/2 = 0.022
        assert abs(u / u0) < 1e-8


# ----- 2. telegraph model, started from a discrete eigenmode -----

def _eigenmode(model, T_a: float, m: int = 1):
    """(mu, v, free dofs) of the discrete mode nearest the continuous root of mode m."""
    M, K, free = linear_matrices(model)
    mu, V = sla.eig(K, M)
    exact = th.telegraph_roots(m * np.pi, DELTA0, T_a, P.rho_ref, P)[0]
    j = int(np.argmin(np.abs(1j * mu - exact)))
    v = V[:, j] / np.max(np.abs(V[:, j]))
    return mu[j], v, free


@pytest.mark.parametrize("name", ["be", "cn", "bdf2"])
def test_telegraph_order_at_fixed_time(name):
    """State after one period against the semi-discrete solution: order p; equals Re(a_N v)."""
    T_a = 1e-3
    model = telegraph_model(8, 2, T_a, integrator=name)
    mu, v, free = _eigenmode(model, T_a)
    stepper = TimeStepper(model, scheme(name), progress=False)
    t_end = np.pi / 2 / abs(mu.imag)          # a quarter period
    errors = []
    for steps in (20, 40, 80, 160):
        dt = t_end / steps
        for f in (model.w, model.w1, model.w2):
            f.x.array[:] = 0.0
            f.x.array[free] = v.real
        stepper.reset()
        stepper.run(t_end, dt)
        y = model.w1.x.array[free]
        # the FE state is the scheme's amplification of this mode, up to the accuracy of the
        # dense QZ eigenvector (|v| = 1; observed ~1e-9, since the velocity and strain entries of
        # M and K are scaled ~1e6 apart) and ~1e-13 per step from the LU solves
        assert np.max(np.abs(y - (amplification(name, mu * dt, steps) * v).real)) < 1e-8
        errors.append(np.max(np.abs(y - (np.exp(mu * t_end) * v).real)))
    orders = observed_orders(errors)
    # |mu| dt <= 0.16: the O(|mu| dt) correction to the leading error term shifts the ratios by
    # less than 0.1 (measured: docs/numerics.md)
    assert np.all(np.abs(orders - ORDER[name]) < 0.15), orders


# ----- 3. energy of the undamped wave at T_g = 0 -----

def undamped_wave_model(name: str, cells: int = 8, degree: int = 2) -> GSHModel:
    """Telegraph fields with T_a = 0 in the spec: the model drops every thermal term."""
    import geometry
    from gsh_dolfinx.model import VelocityBC
    from gsh_dolfinx.scenes import telegraph as tg
    mesh, _, facets = geometry.interval(MPI.COMM_SELF, 1.0, cells)
    spec = ModelSpec(mesh=mesh, facet_tags=facets, fields=tg.FIELDS, terms=tg.TERMS, params=P,
                     rho0=P.rho_ref, Delta0=DELTA0, T_a=0.0, degree=degree,
                     shear0=lambda x: 1e-5 * np.cos(np.pi * x[0]),
                     velocity_bcs=[VelocityBC("y", geometry.BOUNDARY["left"]),
                                   VelocityBC("y", geometry.BOUNDARY["right"])])
    s = scheme(name)
    return GSHModel(spec, s.uses_old_flux, s.uses_history)


def wave_energy(model: GSHModel):
    """int rho v^2/2 + int (w_Delta(u) - w_Delta(-Delta0 I/3)): kinetic plus elastic energy."""
    from dolfinx import fem
    st = model.state(model.w1)
    u0 = -fem.Constant(model.mesh, DELTA0) / 3 * ufl.Identity(3)   # a Constant: no UFL folding
    density = st.rho * ufl.inner(st.v, st.v) / 2 + mat.elastic_energy(st.u, st.rho, P) \
        - mat.elastic_energy(u0, st.rho, P)
    return integral(density, model.mesh)


@pytest.mark.parametrize("name", ["cn", "be", "bdf2"])
def test_energy_of_undamped_wave(name):
    """CN conserves the energy to round-off; BE and BDF2 lose it at the rate |z(omega dt)|^2 per step."""
    model = undamped_wave_model(name)
    assert not (model.terms & {"softening", "shear_relaxation"})   # T_a = 0: thermal terms gone
    model.initial_state()
    energy = wave_energy(model)
    stepper = TimeStepper(model, scheme(name), progress=False)
    omega = np.pi * th.quasi_static_shear_speed(DELTA0, P.rho_ref, P)   # c q_1 at T_g = 0
    dt = 2 * np.pi / (20 * omega)
    values = [energy()]
    stepper.run(60 * dt * (1 + 1e-12), dt, on_step=lambda t, s: values.append(energy()))
    E = np.array(values)
    if name == "cn":
        # exact conservation for a linear system; left: round-off of 60 LU solves and of the
        # energy difference w(u) - w(u0), whose two terms are ~100 times the perturbation energy
        assert np.max(np.abs(E / E[0] - 1)) < 1e-11
        return
    # loss per step from the amplification of the (dominant) first mode; the semi-discrete
    # omega differs from c q_1 by 2e-5 relative (test_convergence) and the mode content of
    # cos(pi x) beyond m = 1 is ~1e-8 of the energy, so the rate matches to 1e-3
    z = amplification(name, -1j * omega * dt, 1) if name == "be" else None
    if name == "be":
        expected = np.abs(z) ** 2
        measured = (E[-1] / E[0]) ** (1 / 60)
    else:          # principal root of (3/2 - mu dt) z^2 - 2 z + 1/2 = 0, after the start-up
        roots = np.roots([1.5 + 1j * omega * dt, -2.0, 0.5])
        expected = np.max(np.abs(roots)) ** 2
        measured = (E[-1] / E[10]) ** (1 / 50)
    assert E[-1] < E[0]
    assert abs(np.log(measured) / np.log(expected) - 1) < 1e-3, (measured, expected)
