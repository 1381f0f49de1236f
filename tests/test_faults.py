"""Adaptive steps and fault handling of TimeStepper, on a nonlinear one-cell model.

The model: T_g alone on one DG0 cell, no shear (prescribed velocity gradient zero),
T_a = 0, so that 2c-4 reduces to rho b dT/dt = -(gamma0 T + gamma1 T^2), with the
closed form T(t) = gamma0 T0 E / (gamma0 + gamma1 T0 (1 - E)), E = exp(-gamma0 t/(rho b)).
Newton needs 2-3 iterations per step (the sink is quadratic), so a small SNES
iteration limit makes steps fail on purpose.
"""

from __future__ import annotations

import numpy as np
import pytest
from dolfinx import mesh as dmesh
from mpi4py import MPI
from petsc4py import PETSc

from gsh_dolfinx import theory as th
from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.model import Fields, GSHModel, ModelSpec
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.timeint import StepFailure, TimeStepper, scheme
from gsh_dolfinx.validation import ParameterError

quiet_jit()
P = Parameters()
T0 = 1e-2          # quadratic regime: gamma1 T0 = 1e4 gamma0
RHO_B = P.rho_ref * th.b(P.rho_ref, P)


def cooling_model(name: str) -> GSHModel:
    """One cell whose granular temperature cools by the sink R(T) = gamma0 T + gamma1 T^2."""
    mesh = dmesh.create_interval(MPI.COMM_SELF, 1, [0.0, 1.0])
    spec = ModelSpec(mesh=mesh, fields=Fields(temperature=True), terms=frozenset(), params=P,
                     rho0=P.rho_ref, Delta0=1e-4, T_a=0.0, T0=T0, degree=1,
                     velocity_gradient=lambda t: np.zeros((3, 3)))
    s = scheme(name)
    return GSHModel(spec, s.uses_old_flux, s.uses_history)


def cooling_exact(t: float) -> float:
    """T(t) of rho b dT/dt = -(gamma0 T + gamma1 T^2), T(0) = T0 (gamma's at rho_ref)."""
    E = np.exp(-P.gamma0 * t / RHO_B)
    return P.gamma0 * T0 * E / (P.gamma0 + P.gamma1 * T0 * (1 - E))


def test_model_is_nonlinear():
    """The quadratic sink makes this a Newton problem, not a single linear solve."""
    assert not cooling_model("be").is_linear


@pytest.mark.parametrize("name", ["be", "cn", "bdf2"])
def test_adaptive_error_follows_tolerance(name):
    """Global error at t_end against rtol: falls as rtol^(p/(p+1)) and stays bounded by it."""
    t_end = 1.0                  # T falls from 1e-2 to 9.1e-4: step sizes must grow 100-fold
    model = cooling_model(name)
    stepper = TimeStepper(model, scheme(name), progress=False)
    tolerances = (1e-3, 1e-4, 1e-5) if name == "be" else (1e-3, 1e-4, 1e-5, 1e-6)
    errors, steps = [], []
    for rtol in tolerances:
        model.initial_state()
        stepper.reset()
        stepper.run(t_end, 1e-5, adaptive=True, rtol=rtol, atol=1e-12)
        assert stepper.t == pytest.approx(t_end, rel=1e-12)
        errors.append(abs(model.w1.x.array[0] - cooling_exact(t_end)) / cooling_exact(t_end))
        steps.append(stepper.stats.steps)
    p = scheme(name).order
    slope = np.polyfit(np.log(tolerances), np.log(errors), 1)[0]
    # Controlling the local error per step to rtol gives steps h ~ rtol^(1/(p+1)) and a global
    # error ~ h^p ~ rtol^(p/(p+1)) (0.5 for BE, 2/3 for CN and BDF2). Measured: BE 0.49, CN 0.62,
    # BDF2 0.64; the start-up steps (taken before the estimate has its history) and the growth
    # limit of 2 per step keep the slope a little below the asymptote: allow 0.1.
    assert abs(slope - p / (p + 1)) < 0.1, (slope, errors)
    # and the error is the tolerance's, not more: error / rtol^(p/(p+1)) within a factor 3 of
    # its mean over the sweep (it is a constant times the tolerance's power)
    scaled = np.array(errors) / np.array(tolerances) ** (p / (p + 1))
    assert scaled.max() / scaled.min() < 3.0, scaled
    # the steps the controller chose grow with 1/rtol^(1/(p+1))
    assert all(a < b for a, b in zip(steps, steps[1:])), steps


def test_failed_newton_step_is_retried_with_smaller_steps():
    """snes_max_it = 2: steps of 0.01 fail, halved steps succeed; the result is that of those steps."""
    model = cooling_model("be")
    stepper = TimeStepper(model, scheme("be"), progress=False, solver_options={"snes_max_it": 2})
    model.initial_state()
    times = [0.0]
    stepper.run(0.1, 0.01, on_step=lambda t, s: times.append(t))
    assert stepper.t == pytest.approx(0.1, rel=1e-12)
    assert stepper.stats.rejected > 0
    assert stepper.stats.steps == len(times) - 1 > 10    # more, smaller steps than 10 of 0.01
    assert max(stepper.stats.snes_its_per_step) <= 2
    retried = model.w1.x.array.copy()
    # independent calculation: the same accepted steps taken directly by an unrestricted Newton
    # (rtol 1e-10 on the residual: both agree to ~1e-10 relative)
    direct_model = cooling_model("be")
    direct = TimeStepper(direct_model, scheme("be"), progress=False)
    direct_model.initial_state()
    for t0, t1 in zip(times, times[1:]):
        direct.run(t1, t1 - t0)
    assert direct.stats.rejected == 0
    assert retried[0] == pytest.approx(direct_model.w1.x.array[0], rel=1e-9)
    # and backward Euler on these steps is within its O(h) error of the closed form
    # (h <= 0.0025, T''/T' ~ 1/t: the first-order error is below 2 % at t = 0.1)
    assert retried[0] == pytest.approx(cooling_exact(0.1), rel=0.02)


def test_adaptive_run_survives_newton_failures():
    """Adaptive BDF2 with snes_max_it = 2: the controller's large steps fail, are halved, and the
    run still meets the accuracy of the unrestricted adaptive run."""
    def run(options):
        model = cooling_model("bdf2")
        stepper = TimeStepper(model, scheme("bdf2"), progress=False, solver_options=options)
        model.initial_state()
        stepper.run(1.0, 1e-5, adaptive=True, rtol=1e-4, atol=1e-12)
        return abs(model.w1.x.array[0] - cooling_exact(1.0)) / cooling_exact(1.0), stepper.stats
    err_free, stats_free = run(None)
    err, stats = run({"snes_max_it": 2})
    assert stats.rejected > stats_free.rejected
    assert max(stats.snes_its_per_step) <= 2
    # Newton failures only shorten steps (halving), they never lengthen them past what the error
    # estimate allows, so the error stays within the tolerance's: at most that of the free run
    # times the spread of error/rtol^(2/3) seen across tolerances (3, see above)
    assert err < 3 * err_free, (err, err_free)


def _fail_after_good_steps(stepper_factory):
    """Run to t = 0.05 normally, then continue with a stepper whose Newton always fails."""
    model = cooling_model("be")
    good = TimeStepper(model, scheme("be"), progress=False)
    model.initial_state()
    good.run(0.05, 0.01)
    last_good = model.w1.x.array.copy()
    bad = stepper_factory(model)
    bad.reset(t=good.t, dt_prev=good.dt_prev)
    with pytest.raises(StepFailure) as info:
        bad.run(0.1, 0.01)
    return model, bad, last_good, str(info.value)


def test_step_failure_after_bounded_retries():
    """snes_max_it = 1: every attempt fails; after max_reductions halvings the run stops, saying where."""
    model, bad, last_good, message = _fail_after_good_steps(
        lambda m: TimeStepper(m, scheme("be"), progress=False, max_reductions=4,
                              solver_options={"snes_max_it": 1}))
    assert bad.stats.rejected == 5                        # the first try and 4 reductions
    assert bad.stats.steps == 0 and bad.t == pytest.approx(0.05)
    assert "t = 0.05" in message and "Newton did not converge" in message
    assert "dt = 0.000625" in message                     # 0.01 / 2^4
    np.testing.assert_array_equal(model.w1.x.array, last_good)   # the last good state is kept
    np.testing.assert_array_equal(model.w.x.array, last_good)


@pytest.fixture
def command_line():
    """Set PETSc options as if given on the command line; removed afterwards."""
    opts, names = PETSc.Options(), []

    def set_option(name: str, value) -> None:
        opts[name] = value
        names.append(name)
    yield set_option
    for name in names:
        opts.delValue(name)


def test_command_line_option_forces_failure(command_line):
    """A command-line SNES option (-gsh_snes_max_it 0) wins over the defaults and fails the step."""
    def failing_stepper(model):
        command_line("gsh_snes_max_it", 0)    # read when the solver is created
        return TimeStepper(model, scheme("be"), progress=False, max_reductions=2)
    model, bad, last_good, message = _fail_after_good_steps(failing_stepper)
    assert bad.stats.rejected == 3
    assert "0 iterations" in message and "t = 0.05" in message
    np.testing.assert_array_equal(model.w1.x.array, last_good)


@pytest.mark.parametrize("kwargs, name", [(dict(dt=0.0), "dt"), (dict(dt=-1e-3), "dt"),
                                          (dict(t_end=np.inf), "t_end"), (dict(rtol=-1.0), "rtol"),
                                          (dict(adaptive=True, atol=0.0, rtol=0.0), "atol")])
def test_bad_step_settings_are_refused_before_stepping(kwargs, name):
    """A bad dt, t_end or tolerance: ParameterError naming it, and the state is untouched."""
    model = cooling_model("be")
    stepper = TimeStepper(model, scheme("be"), progress=False)
    model.initial_state()
    before = model.w1.x.array.copy()
    args = dict(t_end=0.1, dt=0.01) | kwargs
    with pytest.raises(ParameterError, match=name):
        stepper.run(**args)
    assert stepper.stats.steps == 0
    np.testing.assert_array_equal(model.w1.x.array, before)
