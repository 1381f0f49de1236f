"""Plane elastic waves in a prestrained granular medium, from the acoustic tensor of the energy.

At T_g = 0 the GSH equations reduce to (paper, section "Elastic Waves", ew2 with alpha = 0
and the compression kept)
    rho d_t v_i = -d_m pi_im(u),   d_t u_ij = v_ij = sym(grad v)_ij,
with pi = -dw/du. Linearised about a homogeneous prestrain u0, a plane wave
v ~ e exp(i q (n.x - c t)) satisfies
    rho c^2 e_i = K_imkl(u0) n_m n_l e_k,   K = d^2 w / du du,
so c^2 are the eigenvalues of the acoustic tensor Q_ik = K_imkl n_m n_l / rho, and e
the polarisations (one quasi-P, two quasi-S). Since w ~ Delta^2.5 is not quadratic,
K depends on u0: an anisotropic prestress makes the speeds depend on the direction
(stress-induced anisotropy, section granEn).

K is the UFL Hessian of material.elastic_energy, evaluated at one point: it is the
derivative w.r.t. a full 3x3 tensor, so it is projected on symmetric tensors over (i, m)
and (k, l) before contracting with n.
"""

from __future__ import annotations

import functools

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.mesh import create_unit_interval
from mpi4py import MPI

from . import material as mat
from .compat import expression, function_space
from .params import Parameters
from .validation import ParameterError


class EnergyPoint:
    """Energy Hessian K and elastic stress pi of material.py compiled once, evaluated at given (u, rho)."""

    def __init__(self, p: Parameters):
        # One cell on this rank only: the evaluation is pointwise and identical on every rank.
        mesh = create_unit_interval(MPI.COMM_SELF, 1)
        self.u = fem.Constant(mesh, np.zeros((3, 3)))
        self.rho = fem.Constant(mesh, 0.0)
        H = mat.energy_hessian(self.u, self.rho, p)
        pi = mat.elastic_stress(self.u, self.rho, p)
        comps = [H[idx] for idx in np.ndindex(3, 3, 3, 3)] + [pi[idx] for idx in np.ndindex(3, 3)]
        V = function_space(mesh, ufl.FiniteElement("DG", mesh.ufl_cell(), 0))
        self._expr = expression(ufl.as_vector(comps), V)
        self._cells = np.zeros(1, dtype=np.int32)

    def _eval(self, u: np.ndarray, rho: float) -> np.ndarray:
        self.u.value[:] = np.asarray(u, dtype=float)
        self.rho.value = float(rho)
        return self._expr.eval(self._cells).reshape(-1)

    def stiffness(self, u: np.ndarray, rho: float) -> np.ndarray:
        """K_imkl = d^2 w/du_im du_kl on symmetric tensors (minor symmetries imposed), in Pa."""
        return symmetrised(self._eval(u, rho)[:81].reshape(3, 3, 3, 3))

    def stress(self, u: np.ndarray, rho: float) -> np.ndarray:
        """pi_ij = -dw/du_ij (positive in compression), in Pa."""
        return self._eval(u, rho)[81:].reshape(3, 3)


@functools.lru_cache(maxsize=8)
def energy_point(p: Parameters) -> EnergyPoint:
    """The compiled evaluator for one parameter set (cached: one JIT compile per set)."""
    return EnergyPoint(p)


def symmetrised(H: np.ndarray) -> np.ndarray:
    """Projection of a 3x3x3x3 tensor on symmetric tensors in its first and last index pairs."""
    H = 0.5 * (H + H.transpose(1, 0, 2, 3))
    return 0.5 * (H + H.transpose(0, 1, 3, 2))


def acoustic_tensor(K: np.ndarray, n: np.ndarray, rho: float) -> np.ndarray:
    """Q_ik = K_imkl n_m n_l / rho for a unit wave normal n (m^2/s^2)."""
    n = unit(n)
    return np.einsum("imkl,m,l->ik", K, n, n) / rho


def unit(n: np.ndarray) -> np.ndarray:
    """n / |n|; ParameterError for a zero vector."""
    n = np.asarray(n, dtype=float)
    norm = np.linalg.norm(n)
    if not norm > 0:
        raise ParameterError(f"wave normal n = {n.tolist()} is out of range (allowed: |n| > 0)")
    return n / norm


def wave_speeds(K: np.ndarray, n: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Speeds (descending: quasi-P, fast and slow quasi-S) and polarisations (columns) along n."""
    c2, e = np.linalg.eigh(acoustic_tensor(K, n, rho))
    if c2[0] <= 0:
        raise ParameterError(f"acoustic tensor along n = {np.round(n, 6).tolist()} has c^2 = {c2[0]:.3g} "
                             f"m^2/s^2 (allowed: > 0; the prestrain is outside the convex region)")
    order = np.argsort(c2)[::-1]
    return np.sqrt(c2[order]), e[:, order]


def mandel(t: np.ndarray) -> np.ndarray:
    """Components of a symmetric 3x3 tensor in the orthonormal basis material.SYM_BASIS."""
    return np.einsum("aij,ij->a", mat.SYM_BASIS, t)


def from_mandel(c: np.ndarray) -> np.ndarray:
    """The symmetric 3x3 tensor with components c in material.SYM_BASIS."""
    return np.einsum("a,aij->ij", c, mat.SYM_BASIS)


def axial_stress_tensor(axis: np.ndarray, axial: float, lateral: float) -> np.ndarray:
    """Stress with principal value `axial` along the axis and `lateral` across it (Pa, compression > 0)."""
    a = unit(axis)
    return lateral * np.eye(3) + (axial - lateral) * np.outer(a, a)


def prestrain_for_stress(sigma: np.ndarray, rho: float, p: Parameters, rtol: float = 1e-14,
                         max_it: int = 50) -> np.ndarray:
    """The elastic strain u with pi(u) = sigma, by Newton's method on dpi/du = -K (UFL stress and Hessian)."""
    sigma = 0.5 * (np.asarray(sigma, dtype=float) + np.asarray(sigma, dtype=float).T)
    P = np.trace(sigma) / 3
    if not P > 0:
        raise ParameterError(f"mean prestress P = {P:.3g} Pa is out of range (allowed: P > 0)")
    ev = energy_point(p)
    # Start isotropic, scaled so that the pressure is right for P ~ Delta^1.5.
    probe = 1e-4
    P_probe = np.trace(ev.stress(-probe / 3 * np.eye(3), rho)) / 3
    x = mandel(-probe * (P / P_probe) ** (2.0 / 3.0) / 3 * np.eye(3))
    target = mandel(sigma)
    for _ in range(max_it):
        u = from_mandel(x)
        r = mandel(ev.stress(u, rho)) - target
        if np.linalg.norm(r) <= rtol * np.linalg.norm(target):
            return u
        K = np.einsum("aij,ijkl,bkl->ab", mat.SYM_BASIS, ev.stiffness(u, rho), mat.SYM_BASIS)
        step = np.linalg.solve(K, r)                 # pi(x + dx) = pi(x) - K dx
        while np.trace(from_mandel(x + step)) >= 0:  # stay in compression (Delta > 0)
            step *= 0.5
        x = x + step
        if np.linalg.norm(step) <= 1e-15 * np.linalg.norm(x):   # at round-off: pi(u) = sigma
            return from_mandel(x)
    raise ParameterError(f"prestress {np.round(np.linalg.eigvalsh(sigma), 3).tolist()} Pa has no elastic "
                         f"strain within {max_it} Newton steps (allowed: inside the Coulomb yield surface)")


def convexity_margin(u: np.ndarray, rho: float, p: Parameters) -> float:
    """Smallest eigenvalue of the 6x6 Hessian at u over its largest (> 0: energy convex, waves propagate)."""
    K = energy_point(p).stiffness(u, rho)
    M = np.einsum("aij,ijkl,bkl->ab", mat.SYM_BASIS, K, mat.SYM_BASIS)
    ev = np.linalg.eigvalsh(M)
    return float(ev[0] / ev[-1])


def direction_at_angle(theta: float, axis: np.ndarray, across: np.ndarray) -> np.ndarray:
    """Unit vector at angle theta (rad) from the axis, in the plane of axis and `across`."""
    return np.cos(theta) * unit(axis) + np.sin(theta) * unit(across)


def speeds_against_angle(u0: np.ndarray, angles_deg: np.ndarray, rho: float, p: Parameters,
                         axis=(0.0, 0.0, 1.0), across=(1.0, 0.0, 0.0)) -> np.ndarray:
    """(len(angles), 3) speeds quasi-P, fast and slow quasi-S at angles from the axis, for the prestrain u0."""
    K = energy_point(p).stiffness(u0, rho)
    return np.array([wave_speeds(K, direction_at_angle(np.radians(t), np.array(axis), np.array(across)),
                                 rho)[0] for t in angles_deg])
