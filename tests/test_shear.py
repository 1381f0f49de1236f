"""The simple-shear scene: critical state (3b-3a, 2c-6), load/unload slopes (3b-3), outputs, input checks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mpi4py import MPI

from gsh_dolfinx import elements as el
from gsh_dolfinx import theory as th
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import shear
from gsh_dolfinx.validation import ParameterError

quiet_jit()


def quiet(*args, **kwargs) -> None:
    pass


def shared_dir(tmp_path: Path) -> Path:
    """Rank 0's tmp_path on every rank (the writers are collective)."""
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


@pytest.mark.mpi
def test_shear_from_isotropic_prestress_reaches_the_critical_state():
    """T_g, u_s, Delta, P, sigma_s end at theory.critical_state to 1e-6, with few Newton iterations."""
    p = Parameters()
    opts = shear.Options(rate=1.0, pressure=5e4, T0_fraction=0.01, strain=0.02, unload_strain=0.0,
                         strain_step=5e-5, settle=True, settle_times=1e4)
    hist = shear.shear_history(opts, p, None, quiet)
    crit = th.critical_state(el.shear_rate(opts.rate), p.rho_ref, p)
    errors = el.relative_errors(shear.final_state(hist["series"]), crit)
    # BE/BDF2 steady states are exact for any dt; after 1e4 slowest relaxation times the transient
    # is below round-off, and Newton stops at rtol 1e-10 of a residual that is already tiny.
    assert max(errors.values()) < 1e-6, errors
    assert hist["snes_its_max"] <= 4          # measured: 3 (T_g transient), 1-2 per step otherwise
    assert hist["rejected"] == 0


@pytest.mark.mpi
def test_load_unload_slopes_follow_3b3():
    """d u_s/d eps = (1-alpha) -/+ Lambda u_s on loading and unloading, measured at a reversal."""
    p = Parameters()
    # reversal at eps = 0.002 (Lambda eps = 1.5): both slopes are O(1), neither near zero
    opts = shear.Options(rate=1.0, T0_fraction=1.0, strain=0.002, unload_strain=0.001, strain_step=1e-5,
                         settle=False)
    series = shear.shear_history(opts, p, None, quiet)["series"]
    s = shear.reversal_slopes(series, opts, p)
    assert s["Lambda"] == pytest.approx(p.lam * (p.eta1 / p.gamma1) ** 0.5
                                        / (1 + p.gamma0 / (p.gamma1 * th.steady_temperature(
                                            el.shear_rate(opts.rate), 0.0, p.rho_ref, p))) ** 0.5, rel=1e-12)
    # BDF2 at Lambda d_eps = 7.5e-3 and a cubic fit over 10 points: measured errors < 1e-4
    assert s["loading"] == pytest.approx(s["loading_theory"], rel=1e-3)
    assert s["unloading"] == pytest.approx(s["unloading_theory"], rel=1e-3)
    assert s["unloading"] > 5 * s["loading"]      # unloading is stiffer: the hysteresis of Fig. 2


@pytest.mark.mpi
def test_scene_writes_plot_fields_and_summary(tmp_path):
    """run() returns the summary data and writes shear.png and the DG0 XDMF fields."""
    out = shared_dir(tmp_path)
    opts = shear.Options(strain=0.004, unload_strain=0.001, strain_step=5e-5, settle_times=100.0)
    result = shear.run(opts, Parameters(), out, quiet)
    json.dumps(result, default=float)                       # summary.json content is serialisable
    assert (out / "shear.png").exists()
    for name in el.OUTPUT_FIELDS:
        assert (out / f"{name}.xdmf").exists() and (out / f"{name}.h5").exists()
    assert max(result["critical_state_rel_errors"].values()) < 1e-6
    assert "reversal_slopes" in result


def test_cycles_alternate_unloading_and_reloading():
    """cycles = 3: unload, reload, unload, reload, unload by unload_strain; eps ends at strain - unload_strain."""
    opts = shear.Options(strain=0.002, unload_strain=5e-4, cycles=3, strain_step=5e-5, settle=False)
    series = shear.shear_history(opts, Parameters(), None, quiet)["series"]
    legs = series["leg"]
    changes = legs[1:][legs[1:] != legs[:-1]]
    assert list(changes) == [shear.UNLOAD, shear.RELOAD, shear.UNLOAD, shear.RELOAD, shear.UNLOAD]
    assert series["eps"][-1] == pytest.approx(opts.strain - opts.unload_strain, rel=1e-9)
    assert series["eps_s"][-1] == pytest.approx(opts.strain + 5 * opts.unload_strain, rel=1e-9)


def test_bad_options_are_rejected():
    """Out-of-range options raise ParameterError with one line naming the option."""
    for kwargs in (dict(rate=-1.0), dict(strain=0.0), dict(integrator="rk4"), dict(fit_points=1), dict(cycles=0)):
        with pytest.raises(ParameterError) as info:
            shear.Options(**kwargs)
        assert next(iter(kwargs)) in str(info.value) and "\n" not in str(info.value)
