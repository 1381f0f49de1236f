"""Where a time step's time goes: cProfile of the 2D scene's steps and of the 1D telegraph run.

The profile is grouped into assembly (dolfinx assemble/pack/lifting calls), linear solve
(PETSc's own time inside SNES solve, after the Python callbacks are taken out), output
(FieldWriter.write, one write every `write_every` steps as a scene would) and Python
overhead (everything else: the time stepper, callbacks, array copies).
"""

from __future__ import annotations

import cProfile
import dataclasses
import pstats
import tempfile
import time
from pathlib import Path

import ufl

import common as c
from gsh_dolfinx.output import FieldWriter

ASSEMBLY = ("assemble_vector", "assemble_matrix", "pack_coefficients", "apply_lifting", "set_bc",
            "assemble_scalar")


def _group(stats: pstats.Stats) -> tuple[dict, list]:
    """Own time per group, and the top functions by own time."""
    groups = dict(assembly=0.0, solve=0.0, output=0.0, python=0.0)
    rows = []
    output_cum = 0.0
    for (fname, line, func), (cc, nc, tt, ct, callers) in stats.stats.items():
        rows.append((tt, f"{Path(fname).name}:{line}({func})", nc))
        if any(a in func for a in ASSEMBLY):
            groups["assembly"] += tt
        elif "petsc4py.PETSc.SNES" in func and "solve" in func:
            groups["solve"] += tt
        elif func == "write" and fname.endswith("output.py"):
            output_cum = ct
        else:
            groups["python"] += tt
    total = sum(groups.values())
    if output_cum:       # the writer's own calls (interpolate, XDMF) were counted above: move them
        groups["output"] = output_cum
        groups["python"] = max(0.0, total - output_cum - groups["assembly"] - groups["solve"])
    rows.sort(reverse=True)
    return {k: v / total for k, v in groups.items()} | {"total_s": total}, \
        [dict(own_s=t, name=n, calls=k) for t, n, k in rows[:10]]


def profile_2d(dofs: float, steps: int, write_every: int, outdir: Path) -> dict:
    """Profile `steps` steps of the 2D scene with LU and an XDMF write every `write_every` steps."""
    mesh, facets, h = c.mesh_2d(dofs)
    model = c.gsh_model_2d(mesh, facets)
    stepper = c.gsh_stepper(model, c.LU)
    dt = c.stable_dt(h)
    st = model.state(model.w)
    writer = FieldWriter(mesh, outdir, {"v": (st.v, "P1"),
                                        "u_s": (ufl.sqrt(ufl.inner(st.ustar, st.ustar)), "DG0")})
    stepper.run(3 * dt, dt)                     # factorisation and start-up outside the profile
    writer.write(stepper.t)

    def on_step(t: float, step: int) -> None:
        if step % write_every == 0:
            writer.write(t)
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    stepper.run(stepper.t + steps * dt * (1 + 1e-13), dt, on_step=on_step)
    prof.disable()
    wall = time.perf_counter() - t0
    groups, top = _group(pstats.Stats(prof))
    return dict(dofs=c.dofs_of(model.W), steps=steps, write_every=write_every, wall_s=wall,
                per_step_s=wall / steps, fractions=groups, top=top)


def profile_1d(cells: int) -> dict:
    """Profile the telegraph scene's standing-mode run (small 1D system: Python overhead shows)."""
    from gsh_dolfinx.params import Parameters
    from gsh_dolfinx.scenes import telegraph
    o = dataclasses.replace(telegraph.Options(), temperatures="1e-3", modes="1,2,3", cells=cells,
                            steps_per_period=200.0, periods=2.0, pulse=False)
    p = Parameters()
    telegraph.measure_modes(dataclasses.replace(o, steps_per_period=10.0, periods=0.5), p,
                            log=lambda *a: None)          # JIT outside the profile
    prof = cProfile.Profile()
    prof.enable()
    (r, *_) = telegraph.measure_modes(o, p, log=lambda *a: None)
    prof.disable()
    groups, top = _group(pstats.Stats(prof))
    return dict(cells=cells, steps=r["steps"], per_step_s=r["wall_time_s"] / r["steps"],
                fractions=groups, top=top)


def figure(dofs: float, steps: int = 20, write_every: int = 10, cells_1d: int = 48) -> dict:
    """Both profiles."""
    with tempfile.TemporaryDirectory() as tmp:
        two_d = profile_2d(dofs, steps, write_every, Path(tmp))
    return dict(scene_2d=two_d, telegraph_1d=profile_1d(cells_1d))


if __name__ == "__main__":
    import json
    print(json.dumps(figure(3e4)))
