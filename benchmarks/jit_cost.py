"""JIT cost of the 2D scene and of a whole telegraph scene run, cold (empty cache) or warm.

Run it twice with the same fresh XDG_CACHE_HOME (benchmarks/run.py does): the first run
compiles every form with gcc, the second loads them. It counts the compilations per module
(each form must be compiled at most once per run), the JIT requests (a form built again,
e.g. for a new mesh, is a request that loads the cached module) and the time spent in
dolfinx's JIT. Prints one JSON line.
"""

from __future__ import annotations

import collections
import json
import time

import dolfinx.jit
import ffcx.codegeneration.jit as ffcx_jit

import common as c

compiled = collections.Counter()
jit_time = [0.0, 0]

_compile = ffcx_jit._compile_objects


def _counting_compile(decl, ufl_objects, object_names, module_name, *args, **kwargs):
    compiled[module_name] += 1
    return _compile(decl, ufl_objects, object_names, module_name, *args, **kwargs)


_jit = dolfinx.jit.ffcx_jit


def _timed_jit(*args, **kwargs):
    t0 = time.perf_counter()
    try:
        return _jit(*args, **kwargs)
    finally:
        jit_time[0] += time.perf_counter() - t0
        jit_time[1] += 1


ffcx_jit._compile_objects = _counting_compile
dolfinx.jit.ffcx_jit = _timed_jit


def counts(total: float) -> dict:
    """What the JIT did since the counters were last reset."""
    out = dict(total_s=total, jit_s=jit_time[0], jit_calls=jit_time[1], modules_compiled=len(compiled),
               compilations=sum(compiled.values()), compiled_twice=[m for m, k in compiled.items() if k > 1])
    compiled.clear()
    jit_time[:] = [0.0, 0]
    return out


def scene_2d() -> dict:
    """Build the 2D scene with its solver and take one step."""
    t0 = time.perf_counter()
    mesh, facets, h = c.mesh_2d(2e3)
    model = c.gsh_model_2d(mesh, facets)
    stepper = c.gsh_stepper(model, c.LU)
    dt = c.stable_dt(h)
    stepper.run(dt, dt)
    return counts(time.perf_counter() - t0)


def scene_telegraph() -> dict:
    """The telegraph scene with small options: sweep, pulse with XDMF output, work precision."""
    import dataclasses
    import tempfile
    from pathlib import Path

    from gsh_dolfinx.params import Parameters
    from gsh_dolfinx.scenes import telegraph
    small = dict(cells=16, temperatures="1e-3,0.2", modes="1,2", steps_per_period=100.0, periods=1.0,
                 pulse_steps=20.0, output_every=50)
    known = {f.name for f in dataclasses.fields(telegraph.Options)}
    opts = telegraph.Options(**{k: v for k, v in small.items() if k in known})
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        telegraph.run(opts, Parameters(), Path(out), log=lambda *a: None)
    return counts(time.perf_counter() - t0)


def main() -> None:
    """Both measurements, one JSON line."""
    print(json.dumps(dict(scene_2d=scene_2d(), telegraph=scene_telegraph())), flush=True)


if __name__ == "__main__":
    main()
