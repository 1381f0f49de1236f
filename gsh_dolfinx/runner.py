"""Running a scene: check all input before any computation, run, write summary.json.

A run that fails or is interrupted still writes summary.json, with its status and the
message saying where and why it stopped; the output written before stays readable.
Every TimeStepper the scene creates registers with the run: its step, rejection and
SNES/KSP iteration counts go into summary.json ("time_stepping"), and it writes
checkpoint.h5 in the output directory every `checkpoint_every` steps and when
SIGINT/SIGTERM arrives (then the run stops with status "interrupted").
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable

from mpi4py import MPI

from . import __version__
from .output import prepare_directory, write_json
from .params import Parameters, names as material_names
from .scenes import get as get_scene
from .timeint import Interrupted, StepFailure, run_context
from .validation import ParameterError, replace


def rank0_print(*args: Any, **kwargs: Any) -> None:
    """print on rank 0 only, flushed."""
    if MPI.COMM_WORLD.rank == 0:
        print(*args, **kwargs, flush=True)


def configure(scene_name: str, settings: dict[str, str], params_file: str | None = None):
    """(scene module, Parameters, Options) from name=value settings; ParameterError if any is bad."""
    scene = get_scene(scene_name)
    option_names = [f.name for f in dataclasses.fields(scene.Options)]
    material, options = {}, {}
    for name, value in settings.items():
        if name in option_names:
            options[name] = value
        elif name in material_names():
            material[name] = value
        else:
            raise ParameterError(f"unknown name '{name}' for scene '{scene_name}' (scene options: "
                                 f"{', '.join(option_names)}; material parameters: see 'gsh params')")
    base = Parameters.from_toml(params_file) if params_file else Parameters()
    params, opts = base.replace(**material), replace(scene.Options(), options)
    check = getattr(scene, "check", None)
    if check is not None:
        check(params, opts)       # input that needs the material too (e.g. density against rho_cp)
    return scene, params, opts


def run_scene(scene_name: str, settings: dict[str, str], out: str | Path | None = None,
              params_file: str | None = None, log: Callable = rank0_print,
              checkpoint_every: int = 0) -> dict:
    """Run one scene and write summary.json in its output directory; returns the summary."""
    scene, params, opts = configure(scene_name, settings, params_file)
    if checkpoint_every < 0:
        raise ParameterError(f"checkpoint_every = {checkpoint_every} is out of range (allowed: >= 0)")
    comm = MPI.COMM_WORLD
    out_dir = prepare_directory(out or Path("results") / scene_name, comm)
    summary = dict(scene=scene_name, version=__version__, ranks=comm.size, status="running",
                   parameters=params.to_dict(), options=dataclasses.asdict(opts))
    log(f"gsh: scene '{scene_name}' on {comm.size} rank(s), output in {out_dir}/")
    t0 = time.perf_counter()
    with run_context(out_dir / "checkpoint.h5", checkpoint_every) as ctx:
        try:
            summary.update(scene.run(opts, params, out_dir, log))
            if comm.allreduce(ctx.signals.raised, op=MPI.MAX):   # a signal after the last step
                raise Interrupted("interrupted by signal after the last time step")
            summary["status"] = "finished"
        except (StepFailure, Interrupted) as err:
            summary.update(status="interrupted" if isinstance(err, Interrupted) else "failed",
                           message=str(err))
            raise
        finally:
            summary["time_stepping"] = ctx.stats()
            summary["wall_time_s"] = time.perf_counter() - t0
            write_json(out_dir / "summary.json", summary, comm)
    log(f"gsh: finished in {summary['wall_time_s']:.1f} s; summary in {out_dir / 'summary.json'}")
    return summary
