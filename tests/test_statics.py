"""Static GSH stress (T_g = 0): the displacement solver against independent calculations.

The independent side is plain numpy/scipy: the energy 2b-2 typed here once more (a test
may do that; package code may not) and differentiated by complex steps, and ODE or
closed-form solutions of the same equilibrium.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import geometry
from gsh_dolfinx.compat import expression, quiet_jit
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import pile, point_load, silo
from gsh_dolfinx.statics import STANDARD_GRAVITY, StaticProblem, StaticSolver, evaluate
from gsh_dolfinx.validation import ParameterError

quiet_jit()
P = Parameters()
RHO = P.rho_ref
G = STANDARD_GRAVITY


# ----- the energy, independently in numpy -----

def energy_np(u: np.ndarray) -> complex:
    """w_Delta of 2b-2 (C = D = 0) for a 3x3 (possibly complex) strain; Delta > 0 assumed."""
    B = P.B0 * ((RHO - P.rho_bar) / (P.rho_cp - RHO)) ** 0.15
    D = -np.trace(u)
    dev = u - np.trace(u) / 3 * np.eye(3)
    us2 = np.sum(dev * dev)
    return B * np.sqrt(D) * (2 * D**2 / 5 + us2 / P.B_over_A)


def stress_np(u: np.ndarray) -> np.ndarray:
    """pi_ij = -dw/du_ij by complex-step differentiation (exact to round-off)."""
    h = 1e-30
    pi = np.zeros((3, 3))
    for i in range(3):
        for j in range(i, 3):
            E = np.zeros((3, 3), dtype=complex)
            E[i, j] = E[j, i] = 1.0 if i == j else 0.5
            pi[i, j] = pi[j, i] = -energy_np(u.astype(complex) + 1j * h * E).imag / h
    return pi


def uniaxial(e: float) -> np.ndarray:
    """Strain of a column compressed along y (index 1): diag(0, e, 0)."""
    return np.diag([0.0, e, 0.0])


def shared_dir(tmp_path: Path) -> Path:
    """rank 0's tmp_path on every rank (scene output is written collectively)."""
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


# ----- column with frictionless walls: uniaxial strain, against the ODE -----

def column_ode(H: float, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sigma_zz, sigma_xx and U_z at heights z from dsigma/dz = -rho g, dU/dz = -Delta(sigma), U(0) = 0."""
    def Delta_of(s: float) -> float:
        if s <= 0:
            return 0.0
        return brentq(lambda D: stress_np(uniaxial(-D))[1, 1] - s, 0.0, 1e-1, xtol=1e-18, rtol=1e-14)

    def rhs(zz, y):
        return [-RHO * G, -Delta_of(y[0])]
    sol = solve_ivp(rhs, (0.0, H), [RHO * G * H, 0.0], t_eval=z, rtol=1e-10, atol=[1e-8, 1e-16])
    s_zz, U = sol.y
    s_xx = np.array([stress_np(uniaxial(-Delta_of(s)))[0, 0] if s > 0 else 0.0 for s in s_zz])
    return s_zz, s_xx, U


@pytest.mark.mpi
def test_column_matches_uniaxial_ode():
    """Frictionless walls, rough base: sigma_zz, K = sigma_xx/sigma_zz and U_z(z) against the ODE."""
    W, H = 0.25, 1.0
    mesh, _, ft = geometry.rectangle(MPI.COMM_WORLD, W, H, 0.0625)
    B = geometry.BOUNDARY
    solver = StaticSolver(StaticProblem(mesh, ft, P, RHO, fixed={B["bottom"]: (0, 1), B["left"]: (0,),
                                                                 B["right"]: (0,)}, stress_scale=RHO * G * H / 2))
    assert solver.solve().converged
    z = np.linspace(0.0, 0.9 * H, 10)
    pts = np.c_[np.full_like(z, W / 2), z]
    V = fem.FunctionSpace(mesh, ("Lagrange", 2))
    Uz = fem.Function(V)
    Uz.interpolate(expression(solver.U[1], V))
    s_zz = evaluate(solver.project(solver.stress()[1, 1], degree=2), pts)
    s_xx = evaluate(solver.project(solver.stress()[0, 0], degree=2), pts)
    ode_zz, ode_xx, ode_U = column_ode(H, z)
    scale = RHO * G * H
    # the exact sigma_zz is linear in z, but pi of the P2 displacement is not a polynomial: its P2
    # projection is off by 6e-4 rho g H (sigma_zz) and 2e-4 (sigma_xx) on this mesh (measured)
    assert np.max(np.abs(s_zz - ode_zz)) < 1e-3 * scale
    assert np.max(np.abs(s_xx - ode_xx)) < 1e-3 * scale
    # U ~ (H - z)^(5/3) is not smooth at the free top; P2 on h = H/16 gives 1e-5 relative (measured);
    # 1e-4 leaves room, while an error of 1 % in the stiffness shifts U by 0.7 % and fails it
    U_fem = evaluate(Uz, pts)
    assert np.max(np.abs(U_fem - ode_U)) < 1e-4 * np.max(np.abs(ode_U))
    assert np.all(U_fem[1:] < 0)                         # settles downward
    base = solver.reaction(B["bottom"])
    assert abs(base - solver.weight_force()) < 1e-8 * solver.weight_force()


@pytest.mark.mpi
def test_uniform_settlement_is_a_rigid_shift():
    """A base settling uniformly by d moves the column rigidly: same stress, U shifted by -d."""
    W, H, d = 0.25, 1.0, 3e-5
    mesh, _, ft = geometry.rectangle(MPI.COMM_WORLD, W, H, 0.125)
    B = geometry.BOUNDARY

    def column(settlement: dict) -> StaticSolver:
        solver = StaticSolver(StaticProblem(mesh, ft, P, RHO, fixed={B["bottom"]: (0, 1), B["left"]: (0,),
                                                                     B["right"]: (0,)},
                                            settlement=settlement, stress_scale=RHO * G * H / 2))
        assert solver.solve().converged
        return solver
    rigid, settled = column({}), column({B["bottom"]: lambda x: np.full(x.shape[1], -d)})
    pts = np.array([[0.1, 0.2], [0.2, 0.8]])
    s_rigid, s_settled = (evaluate(s.project(s.stress()[1, 1]), pts) for s in (rigid, settled))
    # the energy depends on grad U only: the two solutions differ by the constant -d (Newton tolerance)
    assert np.allclose(s_settled, s_rigid, rtol=1e-8)
    assert np.allclose(settled.U.x.array[1::2] - rigid.U.x.array[1::2], -d, rtol=1e-6)


@pytest.mark.mpi
def test_staged_column_is_hydrostatic():
    """A column built in 4 layers (each stress-free when placed) carries sigma_zz = rho g (H_k - z) at every stage."""
    from dolfinx.mesh import compute_midpoints, meshtags
    from gsh_dolfinx.statics import StagedStaticSolver
    W, H, N = 0.25, 1.0, 4
    mesh, _, ft = geometry.silo(MPI.COMM_WORLD, W, H, 0.0625)      # structured: layer tops are mesh lines
    S = geometry.SILO
    n = mesh.topology.index_map(2).size_local + mesh.topology.index_map(2).num_ghosts
    cells = np.arange(n, dtype=np.int32)
    layer = np.minimum(np.floor(compute_midpoints(mesh, 2, cells)[:, 1] / H * N).astype(np.int32) + 1, N)
    solver = StagedStaticSolver(StaticProblem(mesh, ft, P, RHO, fixed={S["bottom"]: (0, 1), S["axis"]: (0,),
                                                                       S["wall"]: (0,)}, stress_scale=RHO * G * H / 2))
    reports = solver.build(meshtags(mesh, 2, cells, layer), N)
    assert len(reports) == N and all(r.converged for r in reports)
    z = np.linspace(0.05, 0.95, 7)
    s_zz = evaluate(solver.project(solver.stress()[1, 1], degree=2), np.c_[np.full_like(z, W / 2), z])
    # statically determinate: the stress of the last stage is the column's, whatever the history;
    # unplaced cells exert forces ~1e-6 (soft stiffness) and the projection errs by ~6e-4 rho g H
    assert np.max(np.abs(s_zz - RHO * G * (H - z))) < 1e-3 * RHO * G * H
    assert abs(solver.reaction(S["bottom"]) - solver.weight_force()) < 1e-5 * solver.weight_force()


# ----- patch test: homogeneous state under boundary traction -----

@pytest.mark.mpi
def test_patch_homogeneous_compression():
    """Traction -pi(u0) n on two sides, rollers on the others: U reproduces u0 and pi(u0) everywhere."""
    mesh, _, ft = geometry.rectangle(MPI.COMM_WORLD, 1.0, 1.0, 0.5)
    B = geometry.BOUNDARY
    u0 = np.diag([-2e-4, -5e-4, 0.0])                    # plane strain, inside the Coulomb cone
    pi0 = stress_np(u0)
    pi_c = fem.Constant(mesh, pi0[:2, :2].copy())
    solver = StaticSolver(StaticProblem(
        mesh, ft, P, RHO, gravity=0.0, fixed={B["left"]: (0,), B["bottom"]: (1,)},
        tractions={B["right"]: lambda x, n: -ufl.dot(pi_c, n), B["top"]: lambda x, n: -ufl.dot(pi_c, n)},
        stress_scale=float(np.trace(pi0) / 3)))
    assert solver.solve(rtol=1e-12).converged
    pts = np.array([[0.3, 0.7], [0.9, 0.1], [0.5, 0.5]])
    for (i, j) in [(0, 0), (1, 1), (2, 2), (0, 1)]:
        computed = evaluate(solver.project(solver.stress()[i, j]), pts)
        # homogeneous state: exact in P2 up to Newton and projection round-off
        assert np.allclose(computed, pi0[i, j], rtol=0, atol=1e-8 * np.abs(pi0).max())
    grad = evaluate(solver.project(solver.U[0].dx(0)), pts)
    assert np.allclose(grad, u0[0, 0], rtol=1e-8)


# ----- scenes on small meshes -----

@pytest.mark.mpi
def test_silo_janssen(tmp_path):
    """Janssen saturation: global balance to 1e-6, slice balance, fit against A/(P mu K)."""
    opts = silo.Options(height=7.0, size=1.0 / 8, depths=57, fit_bottom=1.0)
    res = silo.run(opts, P, shared_dir(tmp_path), log=lambda *a: None)
    # the consistent reaction plus the wall friction balance weight + overload to solver tolerance
    assert res["equilibrium_rel_error"] < 1e-6
    # slice balance from sampled stresses: discretisation error of the P1 projection (measured 2e-3)
    assert res["slice_balance_max_rel_error"] < 2e-2
    # mu_eff is the wall's friction read back from the computed stress (the BC holds weakly)
    assert abs(res["mu_eff"] - opts.mu_w) < 0.05 * opts.mu_w
    # Janssen's slice balance is exact for the mean stress when K is depth independent; K varies
    # by ~10 % over the fit range (see K_profile), which bounds the relative mismatch of lambda_J
    assert res["janssen_length_rel_diff"] < 0.1
    assert abs(res["sigma_sat_over_rho_g_lambda"] - 1) < 0.1
    assert res["fit_rms_rel"] < 1e-2
    assert (Path(shared_dir(tmp_path)) / "janssen.png").exists()


@pytest.mark.mpi
def test_pile_equilibrium(tmp_path):
    """Wedge and cone: base force = weight (consistent reaction) and the traction integral close to it."""
    opts = pile.Options(size=0.1, samples=21)
    res = pile.run(opts, P, shared_dir(tmp_path), log=lambda *a: None)
    for r in res["piles"]:
        assert r["converged"]
        assert r["equilibrium_rel_error"] < 1e-6
        # the integral of pi_zz over the base differs by the discretisation error (stress singular at the toe)
        assert r["traction_integral_rel_error"] < 3e-2
        assert 0.0 <= r["dip"] < 1.0
        assert r["yield_ratio_max"] < 1.0                  # at 15 deg the state is inside the Coulomb cone


@pytest.mark.mpi
def test_point_load_decay(tmp_path):
    """Force balance to 1e-6 and a Flamant-like 1/z decay of the excess stress under the load."""
    opts = point_load.Options(size=0.15, size_min=0.005)
    res = point_load.run(opts, P, shared_dir(tmp_path), log=lambda *a: None)
    assert res["equilibrium_rel_error"] < 1e-6
    # a line load on a homogeneously prestressed (anisotropic, linearised) half-plane gives s ~ F f(theta)/r;
    # the rigid base at depth H and the depth gradient of the prestress perturb it by O(z/H) ~ 0.25
    # at the end of the fit range: 0.1 in the exponent
    assert abs(res["axial_decay_exponent"] - 1.0) < 0.1


def test_options_rejected():
    """Bad options raise ParameterError naming the option."""
    with pytest.raises(ParameterError, match="shapes"):
        pile.Options(shapes="wedge,dome")
    with pytest.raises(ParameterError, match="history"):
        pile.Options(history="rain")                      # the default shapes include the cone
    with pytest.raises(ParameterError, match="fit_top"):
        silo.Options(height=3.0, fit_top=1.5, fit_bottom=1.0)
    with pytest.raises(ParameterError, match="size_min"):
        point_load.Options(size=0.01, size_min=0.02)
    mesh, _, ft = geometry.rectangle(MPI.COMM_SELF, 1.0, 1.0, 1.0)
    with pytest.raises(ParameterError, match="rho"):
        StaticProblem(mesh, ft, P, 1000.0, stress_scale=1.0)
