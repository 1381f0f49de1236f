"""Closed forms of GSH that the solver is checked against (GSH_MODEL.md, "Closed forms").

Plain floating-point (numpy) calculations, independent of UFL and of the solver, so
that a test comparing the two compares independent calculations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import Parameters


def _factor(rho: float, p: Parameters, n: float) -> float:
    return ((p.rho_cp - rho) / (p.rho_cp - p.rho_ref)) ** n


def stiffness_B(rho: float, p: Parameters) -> float:
    """B(rho) of eq. 2b-4."""
    return p.B0 * ((rho - p.rho_bar) / (p.rho_cp - rho)) ** 0.15


def stiffness_A(rho: float, p: Parameters) -> float:
    """A(rho) = B/(B/A)."""
    return stiffness_B(rho, p) / p.B_over_A


def alpha(T: float, rho: float, p: Parameters) -> float:
    """alpha(T_g, rho) of eq. 2c-3."""
    return p.alpha_bar * _factor(rho, p, p.n_alpha) * T / (p.T_alpha + T)


def alpha1(T: float, rho: float, p: Parameters) -> float:
    """alpha1(T_g, rho) of eq. 2c-3."""
    return p.alpha1_bar * _factor(rho, p, p.n_alpha1) * T / (p.T_alpha + T)


def lam(rho: float, p: Parameters) -> float:
    """lambda(rho)."""
    return p.lam * _factor(rho, p, p.n_lam)


def lam1(rho: float, p: Parameters) -> float:
    """lambda1(rho)."""
    return p.lam1 * _factor(rho, p, p.n_lam1)


def b(rho: float, p: Parameters) -> float:
    """b(rho) of eq. 2b-5."""
    return p.b0 * (1.0 - rho / p.rho_cp) ** p.a


def seismic_pressure(T: float, rho: float, p: Parameters) -> float:
    """P_T = rho^2 a b T_g^2 / (2 (rho_cp - rho)) (2b-5, as printed)."""
    return rho**2 * p.a * b(rho, p) * T**2 / (2.0 * (p.rho_cp - rho))


def tau_T(rho: float, p: Parameters) -> float:
    """Characteristic T_g time rho b / gamma1."""
    return rho * b(rho, p) / (p.gamma1 * _factor(rho, p, p.n_gamma1))


def steady_temperature(v_s: float, v_ll: float, rho: float, p: Parameters) -> float:
    """Root T >= 0 of gamma1 T^2 + gamma0 T = eta1 v_s^2 + zeta1 v_ll^2 (2c-6), cancellation-free."""
    g0 = p.gamma0 * _factor(rho, p, p.n_gamma0)
    g1 = p.gamma1 * _factor(rho, p, p.n_gamma1)
    S = p.eta1 * _factor(rho, p, p.n_eta1) * v_s**2 + p.zeta1 * _factor(rho, p, p.n_zeta1) * v_ll**2
    if S == 0.0:
        return 0.0
    return 2.0 * S / (g0 + math.sqrt(g0**2 + 4.0 * g1 * S))


def elastic_pressure(Delta: float, u_s: float, rho: float, p: Parameters) -> float:
    """P_Delta = sqrt(Delta)(B Delta + A u_s^2/(2 Delta)) (2b-2b, C = D = 0)."""
    return math.sqrt(Delta) * (stiffness_B(rho, p) * Delta + stiffness_A(rho, p) * u_s**2 / (2 * Delta))


def elastic_shear_stress(Delta: float, u_s: float, rho: float, p: Parameters) -> float:
    """pi_s = 2 A sqrt(Delta) u_s (2b-2b, as a norm, C = D = 0)."""
    return 2.0 * stiffness_A(rho, p) * math.sqrt(Delta) * u_s


@dataclass(frozen=True)
class CriticalState:
    """The stationary state of simple shear at constant v_s, v_ll = 0 (3b-3a..3b-4a with 2c-2)."""

    T_g: float
    u_s: float
    Delta: float
    P: float
    sigma_s: float


def critical_state(v_s: float, rho: float, p: Parameters) -> CriticalState:
    """Critical state at shear rate v_s = |v*|, with the full total stress of 2c-2, 2c-2a."""
    T = steady_temperature(v_s, 0.0, rho, p)
    a, a1 = alpha(T, rho, p), alpha1(T, rho, p)
    u_c = (1.0 - a) * v_s / (lam(rho, p) * T)                 # 3b-3a
    Delta_c = a1 * u_c * v_s / (lam1(rho, p) * T)             # 3b-3a
    P_D = elastic_pressure(Delta_c, u_c, rho, p)
    pi_s = elastic_shear_stress(Delta_c, u_c, rho, p)
    eta_g = p.eta1 * _factor(rho, p, p.n_eta1) * T
    P = (1.0 - a) * P_D + seismic_pressure(T, rho, p)          # 2c-2 with v_ll = 0
    # pi*, u* and v* are collinear in the critical state, and each term of 2c-2a points along -v*:
    sigma_s = (1.0 - a) * pi_s + a1 * P_D * u_c + eta_g * v_s
    return CriticalState(T_g=T, u_s=u_c, Delta=Delta_c, P=P, sigma_s=sigma_s)


def quasi_static_shear_speed(Delta0: float, rho: float, p: Parameters) -> float:
    """c_qs = sqrt(A sqrt(Delta0)/rho) for an isotropic prestress Delta0 (shear waves)."""
    return math.sqrt(stiffness_A(rho, p) * math.sqrt(Delta0) / rho)


def telegraph_speed(Delta0: float, T_a: float, rho: float, p: Parameters) -> float:
    """c = (1 - alpha(T_a)) c_qs (ew4)."""
    return (1.0 - alpha(T_a, rho, p)) * quasi_static_shear_speed(Delta0, rho, p)


def telegraph_roots(q: float, Delta0: float, T_a: float, rho: float, p: Parameters) -> np.ndarray:
    """Both roots omega of c^2 q^2 = omega^2 + i omega lambda T_a, for modes exp(i q x - i omega t)."""
    c = telegraph_speed(Delta0, T_a, rho, p)
    damping = lam(rho, p) * T_a / 2.0
    root = np.sqrt(complex(c**2 * q**2 - damping**2))
    if root.real > 0.0:                                   # underdamped: +-root - i damping
        return np.array([root - 1j * damping, -root - 1j * damping])
    fast = -1j * damping - root                           # overdamped: no cancellation in the
    slow = -(c * q) ** 2 / fast if fast != 0 else 0j      # slow root, from the product of roots
    return np.array([slow, fast])


def isotropic_compression(P: float, rho: float, p: Parameters) -> float:
    """Delta0 giving elastic pressure P under isotropic compression, P = B Delta^1.5."""
    return (P / stiffness_B(rho, p)) ** (2.0 / 3.0)
