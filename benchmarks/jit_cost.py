"""JIT cost of the 2D scene, cold (empty cache) or warm; prints one JSON line.

Run it twice with the same fresh XDG_CACHE_HOME (benchmarks/run.py does): the first run
compiles every form with gcc, the second loads them. It counts the compilations per module
(each form must be compiled at most once per run) and the time spent in dolfinx's JIT.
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


def main() -> None:
    """Build the 2D scene with its solver and take one step."""
    t0 = time.perf_counter()
    mesh, facets, h = c.mesh_2d(2e3)
    model = c.gsh_model_2d(mesh, facets)
    stepper = c.gsh_stepper(model, c.LU)
    dt = c.stable_dt(h)
    stepper.run(dt, dt)
    total = time.perf_counter() - t0
    print(json.dumps(dict(total_s=total, jit_s=jit_time[0], jit_calls=jit_time[1],
                          modules_compiled=len(compiled), compilations=sum(compiled.values()),
                          compiled_twice=[m for m, k in compiled.items() if k > 1])), flush=True)


if __name__ == "__main__":
    main()
