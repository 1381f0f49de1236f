"""The GSH material parameter set: typed, immutable, SI units, validated when built.

The default describes dry glass beads of about 1 mm. Where the paper gives a number
it is used (B/A = 5/3, rho_lp = 0.85 rho_cp, a = 0.1, Lambda/Lambda1 ~ 3.3,
tau_T ~ 1e-3 s); the rest is chosen so that the closed forms land where
experiments on glass beads are: shear waves of 100-300 m/s at 10-100 kPa,
critical-state elastic strain u_c ~ 1e-3, 1 - alpha_bar = 0.75.

Units of the granular temperature: T_g is dimensionless, as the paper's time scale
tau_T = rho b / gamma1 requires (GSH_MODEL.md); w_T = rho b T_g^2/2 is then an energy
density through b, eta_g = eta1 T_g a viscosity through eta1, lambda T_g a rate through
lambda. Linearising 2c-4, T_g relaxes at the rate (gamma0 + 2 gamma1 T_g)/(rho b).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import tomli_w

from .validation import INF, ParameterError, check_all, replace, setting


def _p(default: float, symbol: str, unit: str, lo: float, hi: float, doc: str,
       source: str, lo_open: bool = False, hi_open: bool = False) -> Any:
    return setting(default, doc, lo, hi, lo_open, hi_open, symbol=symbol, unit=unit, source=source)


@dataclass(frozen=True)
class Parameters:
    """GSH material parameters (glass beads by default); every value is checked on construction."""

    # --- densities (2b-4) ---
    rho_cp: float = _p(1600.0, "rho_cp", "kg/m^3", 0.0, INF, "random close packing density",
                       "grain density 2500 kg/m^3 x packing fraction 0.64", lo_open=True)
    rho_lp: float = _p(1360.0, "rho_lp", "kg/m^3", 0.0, INF, "random loose packing density",
                       "rho_lp = 0.85 rho_cp (paper, Fig. 1)", lo_open=True)
    rho_ref: float = _p(1500.0, "rho_ref", "kg/m^3", 0.0, INF,
                        "reference density: transport values below are given at it; default scene density",
                        "packing fraction 0.60, between loose and close packing", lo_open=True)
    # --- elastic energy w_Delta (2b-2, 2b-4, 2b-5a, 2b-6) ---
    B0: float = _p(1.5e9, "B_0", "Pa", 0.0, INF, "stiffness scale of B(rho)",
                   "gives c_s = 114 m/s at 10 kPa and 168 m/s at 100 kPa (c ~ P^(1/6))",
                   lo_open=True)
    B_over_A: float = _p(5.0 / 3.0, "B/A", "-", 0.0, INF, "ratio of compressional to shear stiffness",
                         "paper: B/A ~ 5/3, density independent", lo_open=True)
    C_over_B: float = _p(0.0, "C/B", "-", -10.0, 10.0, "third-invariant term of 2b-6",
                         "paper's simplest energy 2b-2 (C = 0)")
    D1: float = _p(0.0, "D_1", "-", 0.0, INF, "higher-order term B0 D1 Delta^3 (2b-5a)",
                   "off by default (paper's Fig. 1 uses 1)")
    D2: float = _p(0.0, "D_2", "-", 0.0, INF, "higher-order term B0 D2 Delta u_s^2 (2b-5a)",
                   "off by default (paper's Fig. 1 uses 2)")
    D3: float = _p(0.0, "D_3", "-", 0.0, INF, "higher-order term B0 D3 u_s^4 (2b-5a)",
                   "off by default (paper's Fig. 1 uses 2)")
    Delta_reg: float = _p(1e-12, "delta", "-", 0.0, 1e-6,
                          "contact regularisation: Delta enters the energy as its smooth positive part",
                          "below any strain of interest (1e-6 .. 1e-2); see material.py",
                          lo_open=True)
    # --- granular heat w_T (2b-5) ---
    b0: float = _p(1.32e-3, "b_0", "m^2/s^2", 0.0, INF, "granular heat coefficient of w_T = rho b T_g^2/2",
                   "tau_T = rho b / gamma1 = 1e-3 s at rho_ref (paper: ~1e-3 s)", lo_open=True)
    a: float = _p(0.1, "a", "-", 0.0, 10.0, "exponent of b = b0 (1 - rho/rho_cp)^a",
                  "paper: a ~ 0.1 from dense flow", lo_open=True)
    # --- transport coefficients at rho_ref (2c-3, 2c-5, density-dependence) ---
    alpha_bar: float = _p(0.25, "alpha_bar", "-", 0.0, 1.0, "saturated softening alpha(T_g -> inf)",
                          "1 - alpha_bar = 0.75, within 0.7-0.8", hi_open=True)
    alpha1_bar: float = _p(280.0, "alpha1_bar", "-", 0.0, INF, "saturated dilatancy coefficient",
                           "Delta_c/u_c = alpha1_bar/Lambda1 = 1.24, inside Coulomb yield (3b-5)")
    T_alpha: float = _p(1e-6, "T_alpha", "-", 0.0, INF, "T_g at which alpha is half saturated",
                        "reached in steady shear at v_s ~ 1e-4 /s (2c-6)", lo_open=True)
    lam: float = _p(7.5e4, "lambda", "1/s", 0.0, INF, "shear relaxation: rate lambda T_g",
                    "Lambda = lambda sqrt(eta1/gamma1) = 750, so u_c = (1-alpha_bar)/Lambda = 1e-3",
                    lo_open=True)
    lam1: float = _p(2.25e4, "lambda_1", "1/s", 0.0, INF, "compressional relaxation: rate lambda1 T_g",
                     "paper: Lambda ~ 3.3 Lambda1", lo_open=True)
    eta1: float = _p(0.15, "eta_1", "Pa s", 0.0, INF, "viscosity eta_g = eta1 T_g",
                     "Bagnold viscosity rho d^2 v_s of 1 mm beads: eta1 sqrt(eta1/gamma1) = 1.5e-3 Pa s^2")
    zeta1: float = _p(0.15, "zeta_1", "Pa s", 0.0, INF, "bulk viscosity zeta_g = zeta1 T_g",
                      "taken equal to eta1 (no data)")
    kappa1: float = _p(1.5e-3, "kappa_1", "Pa m^2/s", 0.0, INF, "T_g diffusion kappa = kappa1 T_g",
                       "diffusion length sqrt(kappa1/gamma1) = 1 mm, a grain diameter")
    gamma0: float = _p(1.5e-3, "gamma_0", "Pa/s", 0.0, INF, "linear T_g relaxation gamma0 T_g",
                       "quasi-elastic below T_g = gamma0/gamma1 = 1e-6 (v_s ~ 1e-4 /s)")
    gamma1: float = _p(1500.0, "gamma_1", "Pa/s", 0.0, INF, "quadratic T_g relaxation gamma1 T_g^2",
                       "tau_T = rho b / gamma1 = 1e-3 s; sqrt(eta1/gamma1) = 0.01 s", lo_open=True)
    # --- density exponents: coefficient(rho) = value(rho_ref) ((rho_cp-rho)/(rho_cp-rho_ref))^n ---
    n_alpha: float = _p(1.0, "n_alpha", "-", -5.0, 5.0, "density exponent of alpha_bar", "paper: ~ (rho_cp - rho)")
    n_alpha1: float = _p(1.0, "n_alpha1", "-", -5.0, 5.0, "density exponent of alpha1_bar", "paper: ~ (rho_cp - rho)")
    n_lam: float = _p(1.0, "n_lambda", "-", -5.0, 5.0, "density exponent of lambda", "paper: ~ (rho_cp - rho)")
    n_lam1: float = _p(1.0, "n_lambda1", "-", -5.0, 5.0, "density exponent of lambda1", "paper: ~ (rho_cp - rho)")
    n_eta1: float = _p(-1.0, "n_eta1", "-", -5.0, 5.0, "density exponent of eta1",
                       "paper, glass beads: ~ 1/(rho_cp - rho); polystyrene: -1.5")
    n_gamma1: float = _p(-1.0, "n_gamma1", "-", -5.0, 5.0, "density exponent of gamma1",
                         "paper, glass beads: ~ 1/(rho_cp - rho); polystyrene: -0.5")
    n_zeta1: float = _p(0.0, "n_zeta1", "-", -5.0, 5.0, "density exponent of zeta1", "paper: none given")
    n_kappa1: float = _p(0.0, "n_kappa1", "-", -5.0, 5.0, "density exponent of kappa1", "paper: none given")
    n_gamma0: float = _p(0.0, "n_gamma0", "-", -5.0, 5.0, "density exponent of gamma0", "paper: none given")

    def __post_init__(self) -> None:
        check_all(self)
        self._check_consistency()

    # -- derived quantities used by the checks and by the closed forms --
    @property
    def rho_bar(self) -> float:
        """Density where B(rho) vanishes, rho_bar = (20 rho_lp - 11 rho_cp)/9 (2b-4)."""
        return (20.0 * self.rho_lp - 11.0 * self.rho_cp) / 9.0

    def _check_consistency(self) -> None:
        if not self.rho_lp < self.rho_cp:
            raise ParameterError(
                f"'rho_lp' = {self.rho_lp:g} must lie below rho_cp = {self.rho_cp:g} "
                f"(allowed: rho_bar < rho_lp < rho_cp)")
        if not self.rho_lp < self.rho_ref < self.rho_cp:
            raise ParameterError(
                f"'rho_ref' = {self.rho_ref:g} must lie in the stable elastic range "
                f"rho_lp < rho_ref < rho_cp = ({self.rho_lp:g}, {self.rho_cp:g})")
        # Critical state inside the Coulomb yield surface, eq. 3b-5: Lambda1/alpha1_bar < sqrt(2B/A).
        Lambda1 = self.lam1 * math.sqrt(self.eta1 / self.gamma1)
        limit = math.sqrt(2.0 * self.B_over_A)
        if Lambda1 > 0.0 and not Lambda1 < limit * self.alpha1_bar:
            raise ParameterError(
                f"'alpha1_bar' = {self.alpha1_bar:g} puts the critical state outside the "
                f"Coulomb yield (eq. 3b-5): allowed alpha1_bar > Lambda1/sqrt(2B/A) = "
                f"{Lambda1 / limit:.6g}")

    # -- construction from and to text --
    def replace(self, **changes: float) -> "Parameters":
        """A copy with some values changed (numbers or numeric strings), validated like a new set."""
        return replace(self, changes)

    def to_dict(self) -> dict[str, float]:
        """The values as a plain dict (name -> float)."""
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        """TOML text of the values, one commented line per parameter."""
        lines = ["# GSH material parameters, SI units (T_g dimensionless)", "[material]"]
        for f in dataclasses.fields(self):
            body = tomli_w.dumps({f.name: getattr(self, f.name)}).strip()
            lines.append(f"{body:<28} # {f.metadata['symbol']} [{f.metadata['unit']}]: "
                         f"{f.metadata['doc']}")
        return "\n".join(lines) + "\n"

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "Parameters":
        """A validated set from the defaults overridden by `values` (numbers or numeric strings)."""
        return cls().replace(**dict(values))

    @classmethod
    def from_toml(cls, path: str | Path) -> "Parameters":
        """A validated set from a TOML file with a [material] table (missing names keep defaults)."""
        try:
            data = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise ParameterError(f"parameter file '{path}' does not exist") from None
        except tomllib.TOMLDecodeError as err:
            raise ParameterError(f"parameter file '{path}' is not valid TOML: {err}") from None
        return cls.from_mapping(data.get("material", data))


def names() -> list[str]:
    """Names of all material parameters, in declaration order."""
    return [f.name for f in dataclasses.fields(Parameters)]


def metadata(name: str) -> Mapping[str, Any]:
    """Symbol, unit, allowed range, meaning and source of one parameter."""
    return {f.name: f.metadata for f in dataclasses.fields(Parameters)}[name]


def markdown_table() -> str:
    """The parameter table for the README: name, symbol, unit, default, meaning, source."""
    rows = ["| name | symbol | unit | default | meaning | source |", "|---|---|---|---|---|---|"]
    defaults = Parameters()
    for f in dataclasses.fields(Parameters):
        m = f.metadata
        rows.append(f"| `{f.name}` | {m['symbol']} | {m['unit']} | {getattr(defaults, f.name):.6g} "
                    f"| {m['doc']} | {m['source']} |")
    return "\n".join(rows) + "\n"
