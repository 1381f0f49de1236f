"""Results do not depend on the number of ranks: the telegraph model on COMM_WORLD against
the same model on COMM_SELF of every rank (run with `mpirun -n 2`; on one rank the two
calculations coincide and the test only checks that it runs).
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from gsh_dolfinx.compat import quiet_jit
from gsh_dolfinx.output import integral, prepare_directory
from gsh_dolfinx.timeint import Interrupted, TimeStepper, run_context, scheme

from test_convergence import telegraph_model
from test_time_integration import wave_energy

quiet_jit()


def shear0(x: np.ndarray) -> np.ndarray:
    """Two modes and a bump, so that the state is not symmetric about the partition."""
    return 1e-6 * (np.cos(np.pi * x[0]) + 0.5 * np.cos(4 * np.pi * x[0]) + np.exp(-((x[0] - 0.3) / 0.1) ** 2))


def amplitude_series(comm: MPI.Comm, name: str, steps: int = 50) -> np.ndarray:
    """Modal amplitudes int u*_xy cos(m pi x), m = 1, 2, and the energy after every step."""
    model = telegraph_model(16, 2, 1e-3, integrator=name, shear0=shear0, comm=comm)
    model.initial_state()
    x = ufl.SpatialCoordinate(model.mesh)
    s_xy = ufl.split(model.w1)[model.block("strain")]
    observables = [integral(s_xy * ufl.cos(m * np.pi * x[0]), model.mesh) for m in (1, 2)]
    observables.append(wave_energy(model))
    stepper = TimeStepper(model, scheme(name), progress=False)
    rows = [[f() for f in observables]]
    stepper.run(steps * 1e-4, 1e-4, on_step=lambda t, s: rows.append([f() for f in observables]))
    return np.array(rows)


@pytest.mark.mpi
@pytest.mark.parametrize("name", ["bdf2", "cn"])
def test_world_equals_self(name):
    """Amplitude and energy series on all ranks equal the serial run to 1e-10 relative."""
    world = amplitude_series(MPI.COMM_WORLD, name)
    serial = amplitude_series(MPI.COMM_SELF, name)
    # same equations, same LU up to the order of the sums: round-off, amplified at most by the
    # ~50 steps of a stable (non-growing) scheme
    scale = np.max(np.abs(serial), axis=0)
    assert np.max(np.abs(world - serial) / scale) < 1e-10


@pytest.mark.mpi
def test_restart_on_two_ranks(tmp_path):
    """SIGTERM on every rank, checkpoint gathered on rank 0, restart scattered back: equal to round-off."""
    comm = MPI.COMM_WORLD
    out = prepare_directory(Path(comm.bcast(str(tmp_path), root=0)), comm)

    def make():
        model = telegraph_model(16, 2, 1e-3, integrator="bdf2", shear0=shear0, comm=comm)
        model.initial_state()
        return model
    model = make()
    TimeStepper(model, scheme("bdf2"), progress=False).run(30 * 1e-4, 1e-4)
    reference = model.w1.x.array.copy()

    def interrupt(t: float, s: int) -> None:
        if s == 11:
            os.kill(os.getpid(), signal.SIGTERM)
    model = make()
    with run_context(out / "checkpoint.h5"):
        stepper = TimeStepper(model, scheme("bdf2"), progress=False)
        with pytest.raises(Interrupted):
            stepper.run(30 * 1e-4, 1e-4, on_step=interrupt)
    model = make()
    stepper = TimeStepper(model, scheme("bdf2"), progress=False)
    stepper.read_checkpoint(out / "checkpoint.h5")
    stepper.run(30 * 1e-4, 1e-4)
    scale = comm.allreduce(np.max(np.abs(reference)), op=MPI.MAX)
    err = comm.allreduce(np.max(np.abs(model.w1.x.array - reference)), op=MPI.MAX)
    assert err <= 1e-12 * scale
