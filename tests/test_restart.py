"""Checkpoint and restart: a run interrupted by SIGTERM and restarted from its checkpoint
equals the uninterrupted run to round-off, in-process (fixed and adaptive steps) and
through the CLI (exit code, checkpoint, earlier output and summary.json stay readable).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.timeint import Interrupted, TimeStepper, run_context, scheme

from test_convergence import telegraph_model
from test_faults import cooling_model

quiet_jit()
REPO = Path(__file__).resolve().parents[1]


def _sigterm_at(step: int):
    """An on_step callback that sends this process SIGTERM after the given step."""
    def on_step(t: float, s: int) -> None:
        if s == step:
            os.kill(os.getpid(), signal.SIGTERM)
    return on_step


def _telegraph(name: str):
    model = telegraph_model(12, 2, 1e-3, integrator=name,
                            shear0=lambda x: 1e-6 * np.cos(np.pi * x[0]) + 3e-7 * np.cos(3 * np.pi * x[0]))
    model.initial_state()
    return model, TimeStepper(model, scheme(name), progress=False)


@pytest.mark.parametrize("name", ["bdf2", "cn"])
def test_restart_equals_uninterrupted_run(name, tmp_path):
    """SIGTERM at step 17 of 40: the checkpoint, read by a fresh model and stepper, continues exactly."""
    dt, t_end = 2e-4, 40 * 2e-4
    model, stepper = _telegraph(name)
    stepper.run(t_end, dt)
    reference = model.w1.x.array.copy()

    path = tmp_path / "checkpoint.h5"
    model, stepper = _telegraph(name)
    with run_context(path) as ctx:
        stepper = TimeStepper(model, scheme(name), progress=False)   # registers with the run
        with pytest.raises(Interrupted, match="t = 0.0034"):
            stepper.run(t_end, dt, on_step=_sigterm_at(17))
    assert ctx.stats()["steps"] == 17
    with h5py.File(path, "r") as h5:             # readable on its own, holds what a restart needs
        assert h5.attrs["step"] == 17 and h5.attrs["t"] == pytest.approx(17 * dt)
        assert h5.attrs["dt_prev"] == pytest.approx(dt)
        assert h5["w1"].shape == h5["w2"].shape == (model.w1.x.array.size,)

    model, stepper = _telegraph(name)
    model.w1.x.array[:] = 0.0                    # the checkpoint, not the initial state, counts
    stepper.read_checkpoint(path)
    stepper.run(t_end, dt)
    assert stepper.stats.steps == 40
    # the same sequence of LU solves on the same data: equal to round-off
    assert np.max(np.abs(model.w1.x.array - reference)) <= 1e-12 * np.max(np.abs(reference))


def test_adaptive_restart_equals_uninterrupted_run(tmp_path):
    """Adaptive BDF2 on the nonlinear cooling cell: history and next step survive the restart."""
    def run(on_step=None):
        model = cooling_model("bdf2")
        model.initial_state()
        stepper = TimeStepper(model, scheme("bdf2"), progress=False)
        stepper.run(0.5, 1e-5, adaptive=True, rtol=1e-4, on_step=on_step)
        return model, stepper
    model, stepper = run()
    reference, steps = model.w1.x.array.copy(), stepper.stats.steps

    path = tmp_path / "checkpoint.h5"
    with run_context(path, every=5):
        with pytest.raises(Interrupted):
            run(_sigterm_at(23))
    model = cooling_model("bdf2")
    stepper = TimeStepper(model, scheme("bdf2"), progress=False)
    attrs = stepper.read_checkpoint(path)
    assert attrs["step"] == 23 and len(attrs["history_times"]) == 4
    stepper.run(0.5, 1e-5, adaptive=True, rtol=1e-4)
    assert stepper.stats.steps == steps
    assert abs(model.w1.x.array[0] - reference[0]) <= 1e-12 * abs(reference[0])


def test_checkpoint_every_n_steps(tmp_path):
    """every = 6: after 20 steps the checkpoint is the state of step 18."""
    model, stepper = _telegraph("bdf2")
    path = tmp_path / "checkpoint.h5"
    states = {}
    with run_context(path, every=6):
        stepper = TimeStepper(model, scheme("bdf2"), progress=False)
        stepper.run(20 * 2e-4, 2e-4,
                    on_step=lambda t, s: states.setdefault(s, model.w1.x.array.copy()))
    with h5py.File(path, "r") as h5:
        assert h5.attrs["step"] == 18
        np.testing.assert_array_equal(h5["w1"][...], states[18])
        np.testing.assert_array_equal(h5["w2"][...], states[17])


def test_restart_refuses_another_scheme(tmp_path):
    """A checkpoint of BDF2 is not silently continued with CN."""
    model, stepper = _telegraph("bdf2")
    stepper.run(3 * 2e-4, 2e-4)
    stepper.write_checkpoint(tmp_path / "c.h5")
    _, other = _telegraph("cn")
    with pytest.raises(ValueError, match="scheme 'bdf2'"):
        other.read_checkpoint(tmp_path / "c.h5")


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own serial subprocess")
def test_sigterm_on_cli_run(tmp_path):
    """SIGTERM during the pulse run of `gsh run telegraph`: exit != 0, checkpoint, XDMF, summary."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "gsh_dolfinx", "run", "telegraph", "--out", str(out),
           "--set", "temperatures=1e-3", "--set", "modes=1", "--set", "cells=8",
           "--set", "periods=0.5", "--set", "steps_per_period=2000", "--set", "output_every=20"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 120
        pulse_output = out / "u_s.h5"
        while not pulse_output.exists() and proc.poll() is None and time.time() < deadline:
            time.sleep(0.1)
        time.sleep(1.0)                      # some steps and writes of the pulse run
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0, stderr
    assert b"interrupted" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and "t = " in summary["message"]
    ts = summary["time_stepping"]
    assert ts["steps"] > 0 and ts["snes_its"] >= ts["steps"] and ts["ksp_its"] > 0
    assert ts["rejected"] == 0 and len(ts["steppers"]) >= 2     # modes, then the pulse
    with h5py.File(out / "checkpoint.h5", "r") as h5:
        assert h5.attrs["t"] > 0 and 0 < h5.attrs["step"] <= ts["steppers"][-1]["steps"]
        assert np.all(np.isfinite(h5["w1"][...]))
    with h5py.File(pulse_output, "r") as h5:                 # the earlier field output
        steps = list(h5["Function"]["u_s"].keys())
        assert len(steps) >= 2
        assert all(np.all(np.isfinite(h5["Function"]["u_s"][k][...])) for k in steps)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial run of a whole scene")
def test_runner_counts_and_periodic_checkpoint(tmp_path):
    """run_scene: summary.json sums the counts of every stepper; checkpoint every 200 steps."""
    from gsh_dolfinx.runner import run_scene
    settings = dict(temperatures="1e-3", modes="1", cells="8", periods="0.5",
                    steps_per_period="60", pulse="False")
    summary = run_scene("telegraph", settings, tmp_path, checkpoint_every=200, log=lambda *a, **k: None)
    assert summary["status"] == "finished"
    ts = summary["time_stepping"]
    each = ts["steppers"]
    assert len(each) >= 2                       # the dispersion run and the work-precision levels
    for key in ("steps", "rejected", "snes_its", "ksp_its"):
        assert ts[key] == sum(s[key] for s in each)
    assert ts["steps"] > 0 and ts["ksp_its"] >= ts["steps"]   # >= one linear solve per step
    assert json.loads((tmp_path / "summary.json").read_text())["time_stepping"] == ts
    with h5py.File(tmp_path / "checkpoint.h5", "r") as h5:
        assert h5.attrs["step"] % 200 == 0 and h5.attrs["step"] > 0
