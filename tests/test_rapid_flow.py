"""The rapid-flow sweep: steady simple shear from 1e-6 to 1e6 /s against the critical state and its asymptotes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from gsh_dolfinx import elements as el
from gsh_dolfinx import theory as th
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import rapid_flow as rf
from gsh_dolfinx.validation import ParameterError

quiet_jit()

FAST = rf.Options(rate_min=1e-6, rate_max=1e6, points_per_decade=2)


def quiet(*args, **kwargs) -> None:
    pass


@pytest.fixture(scope="module")
def sweep():
    return rf.steady_sweep(FAST, Parameters(), None, quiet)


@pytest.mark.mpi
def test_every_rate_reaches_the_critical_state(sweep):
    """12 decades of v_s: T_g, u_s, Delta, P, sigma_s equal theory.critical_state to 1e-6, Newton <= 6 its."""
    theory = rf.closed_form(sweep["v_s"], Parameters())
    for k in rf.QUANTITIES:
        # BE steady states are exact for any dt; what is left is Newton's rtol 1e-10 and round-off
        err = np.max(np.abs(sweep["solver"][k] / theory[k] - 1))
        assert err < 1e-6, (k, err)
    assert sweep["snes_its_max"].max() <= 6          # measured 5, also at 1e6 /s where P_T, eta_g v_s dominate


@pytest.mark.mpi
def test_log_slopes_show_the_three_regimes(sweep):
    """d ln X/d ln v_s: -2 (P) and -1 (sigma_s) quasi-elastic, 0 on the plateau, 2 in the Bagnold regime."""
    v = sweep["v_s"]
    s_P, s_s = (rf.log_slopes(v, sweep["solver"][k]) for k in ("P", "sigma_s"))
    # Quasi-elastic (T_g = eta1 v_s^2/gamma0 << T_alpha): u_c = (1-alpha) gamma0/(lambda eta1 v_s) ~ 1/v_s
    # while Delta_c -> alpha1_bar (1-alpha) gamma0/(lambda lambda1 eta1 T_alpha) is constant, so
    # sigma_s ~ sqrt(Delta) u_s ~ v_s^-1 and P ~ A u_s^2/sqrt(Delta) ~ v_s^-2. Corrections at 1e-6 /s:
    # T_g/T_alpha = gamma1 T_g/gamma0 = 1e-4, plus the one-sided difference at the end of the grid.
    assert s_s[0] == pytest.approx(-1.0, abs=0.02)
    assert s_P[0] == pytest.approx(-2.0, abs=0.02)
    # Plateau: alpha saturated (T_alpha/T_g = 1e-4 at 1 /s), h = 1 + O(1e-4), viscous part 2e-8
    i1 = int(np.argmin(np.abs(np.log(v))))
    assert abs(s_s[i1]) < 1e-3 and abs(s_P[i1]) < 1e-3
    # Bagnold: P, sigma_s = e1 + e2 v_s^2 with e2 v_s^2 / e1 ~ 1e3 .. 2e4 at 1e6 /s
    assert s_s[-1] > 1.99 and s_P[-1] > 1.99


@pytest.mark.mpi
def test_sum_stress_law_in_the_rapid_flow(sweep):
    """For v_s >= 1 /s: P = e1 + e2 v_s^2, sigma_s = e1' + e2' v_s^2 to 1e-3 ('sum stress df')."""
    p = Parameters()
    rho = p.rho_ref
    v = sweep["v_s"]
    i1 = int(np.argmin(np.abs(np.log(v))))
    # e1: the solver's own rate-independent plateau at 1 /s; e2 from the coefficients only:
    # T_g = v_s sqrt(eta1/gamma1) (h = 1), P_T = rho^2 a b T_g^2 / (2 (rho_cp - rho)), eta_g v_s = eta1 T_g v_s
    c = math.sqrt(p.eta1 / p.gamma1)
    e2 = dict(P=th.seismic_pressure(c, rho, p), sigma_s=p.eta1 * c)
    fast = v >= 1.0
    for k in ("P", "sigma_s"):
        e1 = sweep["solver"][k][i1] - e2[k] * v[i1] ** 2
        law = e1 + e2[k] * v[fast] ** 2
        # the neglected: T_alpha/T_g and gamma0/(gamma1 T_g) <= 1e-4 at 1 /s, shrinking with v_s
        assert np.max(np.abs(sweep["solver"][k][fast] / law - 1)) < 1e-3, k
    # and the rapid-flow part does dominate at the top of the sweep
    assert e2["P"] * v[-1] ** 2 > 1e3 * (sweep["solver"]["P"][i1])


@pytest.mark.mpi
def test_scene_writes_plot_fields_and_summary(tmp_path):
    """run() returns serialisable summary data and writes rapid_flow.png and the DG0 fields."""
    out = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))
    result = rf.run(rf.Options(rate_min=1e-2, rate_max=1e2, points_per_decade=1), Parameters(), out, quiet)
    json.dumps(result, default=lambda x: x.tolist() if hasattr(x, "tolist") else float(x))
    assert (out / "rapid_flow.png").exists()
    for name in el.OUTPUT_FIELDS:
        assert (out / f"{name}.xdmf").exists()
    assert max(result["max_rel_errors"].values()) < 1e-6
    b = result["regime_bounds"]
    assert b["coulomb_yield"] < b["quasi_elastic"] < b["bagnold"]


def test_bad_options_are_rejected():
    """rate_max must exceed rate_min; rates must be positive."""
    for kwargs in (dict(rate_min=1.0, rate_max=0.5), dict(rate_min=0.0), dict(points_per_decade=0)):
        with pytest.raises(ParameterError) as info:
            rf.Options(**kwargs)
        assert "\n" not in str(info.value)
