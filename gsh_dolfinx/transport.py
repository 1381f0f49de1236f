"""GSH transport coefficients and their T_g and density dependence (2c-3, 2c-5, density-dependence).

Each density-dependent coefficient is its value at `rho_ref` times
((rho_cp - rho)/(rho_cp - rho_ref))^n, with the exponent n a parameter.
All functions take UFL operands (or plain floats, for the closed forms).
"""

from __future__ import annotations

from .material import Operand
from .params import Parameters


def density_factor(rho: Operand, p: Parameters, n: float) -> Operand:
    """((rho_cp - rho)/(rho_cp - rho_ref))^n; 1 for n = 0."""
    if n == 0.0:
        return 1.0
    return ((p.rho_cp - rho) / (p.rho_cp - p.rho_ref)) ** n


def saturation(T_g: Operand, p: Parameters) -> Operand:
    """T_g/(T_alpha + T_g): how far alpha and alpha1 are saturated (2c-3)."""
    return T_g / (p.T_alpha + T_g)


def alpha(T_g: Operand, rho: Operand, p: Parameters) -> Operand:
    """Softening alpha = alpha_bar(rho) T_g/(T_alpha + T_g) (2c-3)."""
    return p.alpha_bar * density_factor(rho, p, p.n_alpha) * saturation(T_g, p)


def alpha1(T_g: Operand, rho: Operand, p: Parameters) -> Operand:
    """Dilatancy alpha1 = alpha1_bar(rho) T_g/(T_alpha + T_g) (2c-3)."""
    return p.alpha1_bar * density_factor(rho, p, p.n_alpha1) * saturation(T_g, p)


def shear_relaxation(rho: Operand, p: Parameters) -> Operand:
    """lambda(rho); the shear strain relaxes at rate lambda T_g (2c-8)."""
    return p.lam * density_factor(rho, p, p.n_lam)


def compression_relaxation(rho: Operand, p: Parameters) -> Operand:
    """lambda1(rho); the compression relaxes at rate lambda1 T_g (2c-7xx)."""
    return p.lam1 * density_factor(rho, p, p.n_lam1)


def eta1(rho: Operand, p: Parameters) -> Operand:
    """eta1(rho), the T_g-slope of the shear viscosity."""
    return p.eta1 * density_factor(rho, p, p.n_eta1)


def zeta1(rho: Operand, p: Parameters) -> Operand:
    """zeta1(rho), the T_g-slope of the bulk viscosity."""
    return p.zeta1 * density_factor(rho, p, p.n_zeta1)


def kappa1(rho: Operand, p: Parameters) -> Operand:
    """kappa1(rho), the T_g-slope of the T_g conductivity."""
    return p.kappa1 * density_factor(rho, p, p.n_kappa1)


def gamma0(rho: Operand, p: Parameters) -> Operand:
    """gamma0(rho), linear T_g relaxation (2c-5)."""
    return p.gamma0 * density_factor(rho, p, p.n_gamma0)


def gamma1(rho: Operand, p: Parameters) -> Operand:
    """gamma1(rho), quadratic T_g relaxation (2c-5)."""
    return p.gamma1 * density_factor(rho, p, p.n_gamma1)


def shear_viscosity(T_g: Operand, rho: Operand, p: Parameters) -> Operand:
    """eta_g = eta1 T_g (2c-3)."""
    return eta1(rho, p) * T_g


def bulk_viscosity(T_g: Operand, rho: Operand, p: Parameters) -> Operand:
    """zeta_g = zeta1 T_g (2c-3)."""
    return zeta1(rho, p) * T_g


def conductivity(T_g: Operand, rho: Operand, p: Parameters) -> Operand:
    """kappa = kappa1 T_g (2c-3)."""
    return kappa1(rho, p) * T_g


def temperature_relaxation(T: Operand, rho: Operand, p: Parameters) -> Operand:
    """R(T) = gamma0 T + gamma1 T^2, the T_g sink gamma T^2 of 2c-4 with gamma = gamma0 + gamma1 T (2c-5)."""
    return gamma0(rho, p) * T + gamma1(rho, p) * T**2
