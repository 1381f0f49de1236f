"""Spatial accuracy and stability of the P_k / DG_(k-1) pairing, by a discrete eigen-analysis.

The telegraph model (v_y in P_k, u*_xy in DG_(k-1), T_g = T_a held) is linear,
M d_t y = K y. Its mass matrix M and K = dF/dy are assembled with dolfinx from the
model's own Jacobian form (with the step coefficients set so that the Jacobian is M,
then -K), the Dirichlet dofs are removed, and scipy.linalg.eig gives the semi-discrete
frequencies omega = i mu of K y = mu M y. They are compared with the roots of the
continuous dispersion relation c^2 q_m^2 = omega^2 + i omega lambda T_a, q_m = m pi / L
(v_y = 0 at both ends, u*_xy ~ cos(q_m x)), and with the uniform-strain mode of the
physics, d_t u* = -lambda T_a u* (omega = -i lambda T_a; a true zero mode at T_a = 0).
A mixed method of degree k has eigenvalue errors O(h^(2k)) for a smooth mode.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from mpi4py import MPI

import dolfinx.fem.petsc as fem_petsc
from dolfinx import fem

import geometry
from gsh_dolfinx import theory as th
from gsh_dolfinx.compat import form, quiet_jit
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import telegraph as tg

quiet_jit()
P = Parameters()
PRESSURE = 5e4
DELTA0 = th.isotropic_compression(PRESSURE, P.rho_ref, P)
LENGTH = 1.0


def _dense(A) -> np.ndarray:
    A.assemble()
    ai, aj, av = A.getValuesCSR()
    return sp.csr_matrix((av, aj, ai), shape=A.getSize()).toarray()


def free_dofs(model) -> np.ndarray:
    """Dofs not fixed by the velocity boundary conditions (serial)."""
    marker = fem.Function(model.W)
    for g, _ in model._bc_values:
        g.x.array[:] = 1.0
    fem.set_bc(marker.x.array, model.bcs)
    for g, _ in model._bc_values:
        g.x.array[:] = 0.0
    return np.flatnonzero(marker.x.array == 0.0)


def linear_matrices(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dense M, K of M d_t y = K y on the free dofs (serial), from the model's Jacobian form."""
    a = form(model.jacobian)
    for f in (model.w, model.w1, model.w2):
        f.x.array[:] = 0.0
    model.set_coefficients(1.0, (1.0, 0.0, 0.0), (0.0, 0.0))   # residual = M y
    M = _dense(fem_petsc.assemble_matrix(a))
    model.set_coefficients(1.0, (0.0, 0.0, 0.0), (1.0, 0.0))   # residual = -F(y)
    K = -_dense(fem_petsc.assemble_matrix(a))
    free = free_dofs(model)
    return M[np.ix_(free, free)], K[np.ix_(free, free)], free


def telegraph_model(cells: int, degree: int, T_a: float, integrator: str = "be", shear0=None,
                    comm: MPI.Comm = MPI.COMM_SELF):
    """The telegraph scene's model on [0, LENGTH] at ambient T_a."""
    mesh, _, facets = geometry.interval(comm, LENGTH, cells)
    opts = tg.Options(cells=cells, degree=degree, pressure=PRESSURE)
    model = tg.build_model(mesh, facets, opts, P, DELTA0, integrator, shear0)
    model.T_held.value = T_a
    model.T_ambient.value = T_a
    return model


def discrete_frequencies(cells: int, degree: int, T_a: float) -> np.ndarray:
    """Semi-discrete omega = i mu of K y = mu M y, sorted by modulus."""
    M, K, _ = linear_matrices(telegraph_model(cells, degree, T_a))
    omega = 1j * sla.eigvals(K, M)
    return omega[np.argsort(np.abs(omega))]


def continuous_frequencies(m_max: int, T_a: float) -> np.ndarray:
    """Both roots of every mode m = 1..m_max and the uniform-strain relaxation -i lambda T_a."""
    roots = [r for m in range(1, m_max + 1)
             for r in th.telegraph_roots(m * np.pi / LENGTH, DELTA0, T_a, P.rho_ref, P)]
    return np.array(roots + [-1j * th.lam(P.rho_ref, P) * T_a])


T_UNDERDAMPED = 1e-3   # lambda T_a / 2 = 37.5 1/s against c q_1 = 352 1/s: damped waves


@pytest.mark.parametrize("degree, levels", [(1, (4, 8, 16)), (2, (4, 8, 16)), (3, (2, 4, 8))])
def test_eigenvalue_error_is_order_2k(degree, levels):
    """The error of omega_1 (and omega_2) under h halving falls as h^(2k)."""
    errors = []
    for n in levels:
        omega = discrete_frequencies(n, degree, T_UNDERDAMPED)
        errs = []
        for m in (1, 2):
            exact = th.telegraph_roots(m * np.pi / LENGTH, DELTA0, T_UNDERDAMPED, P.rho_ref, P)[0]
            errs.append(np.min(np.abs(omega - exact)) / abs(exact))
        errors.append(errs)
    errors = np.array(errors)
    orders = np.log2(errors[:-1] / errors[1:])
    # Asymptotic rate 2k; the next term of the error expansion is O(h^2) relative to the
    # leading one, so on these meshes (q_2 h <= pi/2 for the coarsest P1..P3 levels used) the
    # measured rate of the finest pair is within 0.3 of 2k (figures: docs/numerics.md).
    assert abs(orders[-1, 0] - 2 * degree) < 0.3, orders
    assert abs(orders[-1, 1] - 2 * degree) < 0.3, orders


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_no_spurious_modes(degree):
    """Every discrete frequency of a resolved mode matches a continuous one, one to one."""
    n = 8
    omega = discrete_frequencies(n, degree, T_UNDERDAMPED)
    assert omega.size == 2 * n * degree - 1     # free dofs: n k - 1 velocity + n k strain
    m_res = n * degree // 4                     # >= 8 dofs per wavelength 2L/m
    exact = continuous_frequencies(m_res, T_UNDERDAMPED)
    cutoff = 1.05 * np.max(np.abs(exact))
    below = omega[np.abs(omega) < cutoff]
    # one to one: as many discrete as continuous frequencies below the cutoff, each continuous
    # one with its own nearest discrete one
    assert below.size == exact.size, (below, exact)
    nearest = [int(np.argmin(np.abs(below - e))) for e in exact]
    assert len(set(nearest)) == exact.size
    # Resolved modes (8 or more dofs per wavelength) are within 3 % of the continuous root; the
    # worst case is P1 at m = 2, 8 cells, whose O(h^2) error is 2.6 % (docs/numerics.md).
    rel = np.abs(below[nearest] - exact) / np.abs(exact)
    assert rel.max() < 0.03, rel


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_zero_modes_are_the_physical_ones(degree):
    """At T_g = 0 the undamped wave has exactly one zero mode (uniform shear, v = 0); all else is real."""
    n = 6
    omega = discrete_frequencies(n, degree, 0.0)
    scale = np.pi / LENGTH * th.telegraph_speed(DELTA0, 0.0, P.rho_ref, P)
    # zero to the eigensolver's round-off relative to the first wave frequency
    assert np.sum(np.abs(omega) < 1e-8 * scale) == 1
    # no damping and no growth without T_g: Im omega = 0 to round-off
    assert np.max(np.abs(omega.imag)) < 1e-8 * np.max(np.abs(omega))
    # the wave frequencies come in +- pairs
    nonzero = np.sort(omega.real[np.abs(omega) >= 1e-8 * scale])
    assert np.allclose(nonzero, -nonzero[::-1], rtol=1e-8, atol=1e-8 * scale)


@pytest.mark.slow
@pytest.mark.parametrize("degree", [1, 2, 3])
def test_eigenvalue_convergence_study(degree):
    """Longer study: five levels for m = 1..3, rates printed for docs/numerics.md."""
    levels = (2, 4, 8, 16, 32) if degree < 3 else (2, 4, 8, 16)
    errors = []
    for n in levels:
        omega = discrete_frequencies(n, degree, T_UNDERDAMPED)
        errors.append([np.min(np.abs(omega - e)) / abs(e) for e in
                       (th.telegraph_roots(m * np.pi / LENGTH, DELTA0, T_UNDERDAMPED, P.rho_ref, P)[0]
                        for m in (1, 2, 3))])
    errors = np.array(errors)
    orders = np.log2(errors[:-1] / errors[1:])
    print(f"\nP{degree}/DG{degree - 1}: h = L/{levels}\nerrors\n{errors}\norders\n{orders}")
    # rate of the mode m = 3 at the two finest levels (still above the round-off floor)
    assert abs(orders[-1, 2] - 2 * degree) < 0.3
