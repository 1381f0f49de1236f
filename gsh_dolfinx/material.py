"""The GSH energy and everything derived from it by differentiation (section 2 of the paper).

The energy is written once, in `elastic_energy` and `granular_heat_energy`; stresses
and pressures are obtained from them by `ufl.diff`, never typed in.

Every function takes UFL operands (Functions, split components, Constants or
expressions). Strain tensors of any size d x d (d = 1, 2, 3) are read as the upper
left block of a 3 x 3 tensor with zeros elsewhere: a 1D or 2D mesh describes a state
that is uniform along the missing axes (plane strain), and the invariants are those
of the 3 x 3 tensor, as the theory requires.

Contact regularisation (Delta <= 0, grains losing contact): the energy is a function
of the smooth positive part Delta+ = (Delta + sqrt(Delta^2 + delta^2))/2, with
delta = `Parameters.Delta_reg` (default 1e-12). For Delta >> delta this is Delta to
round-off (relative change delta^2/(4 Delta^2)); for Delta < 0 it decays like
delta^2/(4|Delta|), so energy and stress go to zero (no tension) and nothing is NaN.
It is evaluated in a cancellation-free form on each side of Delta = 0.
"""

from __future__ import annotations

import numpy as np
import ufl

from .params import Parameters

Operand = ufl.core.expr.Expr


def as_3d(t: Operand) -> Operand:
    """The 3 x 3 tensor whose upper-left block is the d x d tensor t (zeros elsewhere)."""
    t = ufl.as_ufl(t)
    d = t.ufl_shape[0]
    if d == 3:
        return t
    return ufl.as_matrix([[t[i, j] if (i < d and j < d) else 0 for j in range(3)] for i in range(3)])


def compression(u: Operand) -> Operand:
    """Delta = -tr(u), positive in compression."""
    return -ufl.tr(as_3d(u))


def deviator(t: Operand) -> Operand:
    """Traceless part t* = t - tr(t) I/3 of the 3 x 3 tensor."""
    t = as_3d(t)
    return t - ufl.tr(t) / 3 * ufl.Identity(3)


def norm(t: Operand) -> Operand:
    """Norm sqrt(t:t); for a deviator this is u_s, pi_s or v_s of GSH_MODEL.md."""
    return ufl.sqrt(ufl.inner(t, t))


def contact_part(Delta: Operand, delta: float) -> Operand:
    """Smooth positive part Delta+ of the compression (the contact regularisation above)."""
    root = ufl.sqrt(Delta**2 + delta**2)
    return ufl.conditional(ufl.gt(Delta, 0), (Delta + root) / 2, delta**2 / (2 * (root - Delta)))


def stiffness_B(rho: Operand, p: Parameters) -> Operand:
    """B(rho) = B0 ((rho - rho_bar)/(rho_cp - rho))^0.15 (2b-4)."""
    return p.B0 * ((rho - p.rho_bar) / (p.rho_cp - rho)) ** 0.15


def stiffness_A(rho: Operand, p: Parameters) -> Operand:
    """A(rho) = B(rho) / (B/A), with B/A density independent."""
    return stiffness_B(rho, p) / p.B_over_A


def elastic_energy(u: Operand, rho: Operand, p: Parameters) -> Operand:
    """w_Delta of eqs. 2b-2, 2b-6 and 2b-5a (energy density, Pa)."""
    D = contact_part(compression(u), p.Delta_reg)
    us = deviator(u)
    us2 = ufl.inner(us, us)
    ut3 = ufl.tr(us * us * us)
    B = stiffness_B(rho, p)
    w = B * ufl.sqrt(D) * (2 * D**2 / 5 + us2 / p.B_over_A)                   # 2b-2
    if p.C_over_B != 0.0:
        w -= B * ufl.sqrt(D) * p.C_over_B * ut3 / D                           # 2b-6
    if p.D1 or p.D2 or p.D3:
        w -= p.B0 * (p.D1 * D**3 + p.D2 * D * us2 + p.D3 * us2**2)           # 2b-5a
    return w


def elastic_stress(u: Operand, rho: Operand, p: Parameters) -> Operand:
    """pi_ij = -d w_Delta / d u_ij (2-2), a 3 x 3 tensor, by UFL differentiation."""
    uv = ufl.variable(as_3d(u))
    return -ufl.diff(elastic_energy(uv, rho, p), uv)


def elastic_pressure(u: Operand, rho: Operand, p: Parameters) -> Operand:
    """P_Delta = tr(pi)/3 (2b-2b)."""
    return ufl.tr(elastic_stress(u, rho, p)) / 3


def elastic_shear_stress(u: Operand, rho: Operand, p: Parameters) -> Operand:
    """pi_s = |pi*| (2b-2b, as a norm)."""
    return norm(deviator(elastic_stress(u, rho, p)))


def energy_hessian(u: Operand, rho: Operand, p: Parameters) -> Operand:
    """d^2 w_Delta / du du, a 3x3x3x3 tensor (the stiffness of eq. 3a-1)."""
    uv = ufl.variable(as_3d(u))
    return ufl.diff(ufl.diff(elastic_energy(uv, rho, p), uv), uv)


def coulomb_yield_ratio(u: Operand, rho: Operand, p: Parameters) -> Operand:
    """(pi_s/P_Delta)/sqrt(2A/B): below 1 inside the Coulomb (Drucker-Prager) yield surface (2b-3)."""
    return elastic_shear_stress(u, rho, p) / elastic_pressure(u, rho, p) / np.sqrt(2.0 / p.B_over_A)


# Orthonormal basis of symmetric 3x3 tensors (Mandel), used to read the Hessian as a 6x6 matrix.
_SYM_BASIS = []
for _i, _j in [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]:
    _E = np.zeros((3, 3))
    _E[_i, _j] = _E[_j, _i] = 1.0
    _SYM_BASIS.append(_E / np.linalg.norm(_E))
SYM_BASIS = np.array(_SYM_BASIS)


def hessian_matrix(u: Operand, rho: Operand, p: Parameters) -> Operand:
    """The energy Hessian on symmetric strains as a 6x6 UFL matrix in an orthonormal basis."""
    H = energy_hessian(u, rho, p)
    i, j, k, l = ufl.indices(4)
    E = [ufl.as_matrix(b.tolist()) for b in SYM_BASIS]
    return ufl.as_matrix([[E[a][i, j] * H[i, j, k, l] * E[b][k, l] for b in range(6)] for a in range(6)])


def smallest_eigenvalue(hessians: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue of each 6x6 Hessian in an array (..., 6, 6): negative = energy not convex."""
    h = np.asarray(hessians).reshape(-1, 6, 6)
    return np.linalg.eigvalsh(0.5 * (h + h.transpose(0, 2, 1)))[:, 0]


def granular_heat_coefficient(rho: Operand, p: Parameters) -> Operand:
    """b(rho) = b0 (1 - rho/rho_cp)^a (2b-5)."""
    return p.b0 * (1 - rho / p.rho_cp) ** p.a


def granular_heat_energy(rho: Operand, s_g: Operand, p: Parameters) -> Operand:
    """w_T = s_g^2 / (2 rho b) in terms of the granular entropy density s_g (2b-2)."""
    return s_g**2 / (2 * rho * granular_heat_coefficient(rho, p))


def granular_entropy(rho: Operand, T_g: Operand, p: Parameters) -> Operand:
    """s_g = rho b T_g, from T_g = d w_T / d s_g."""
    return rho * granular_heat_coefficient(rho, p) * T_g


def seismic_pressure(rho: Operand, T_g: Operand, p: Parameters) -> Operand:
    """P_T = -d(w_T V)/dV at fixed mass rho V and entropy s_g V (2a-1), by UFL differentiation."""
    J = ufl.variable(ufl.as_ufl(1.0))            # volume ratio V/V0, evaluated at J = 1
    s_g = granular_entropy(rho, T_g, p)
    return -ufl.diff(J * granular_heat_energy(rho / J, s_g / J, p), J)
