"""`make bench`: every performance figure of gsh-dolfinx as a ratio measured in one run.

    .venv/bin/python benchmarks/run.py [--quick] [--only ratio,newton,mpi,size,wp,jit,profile]
                                       [--package DIR]
    BENCH_QUICK=1 make bench             (the same as --quick)

Writes benchmarks/results.json (all numbers, the machine, the load average at start and end)
and benchmarks/results.md (the table the README quotes). Sizes are measured in subprocesses
(one per size and solver, so that peak memory is that size's), the MPI figure under mpirun.
--package DIR benchmarks another copy of the package (A/B measurement of a proposed change).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", default=os.environ.get("BENCH_QUICK", "") not in ("", "0"),
                    help="small sizes, a few minutes (also BENCH_QUICK=1)")
    ap.add_argument("--only", default="", help="comma-separated subset of figures")
    ap.add_argument("--package", default="", help="directory holding another gsh_dolfinx copy")
    ap.add_argument("--out", default=str(HERE), help="directory of results.json and results.md")
    return ap.parse_args()


ARGS = _args()
if ARGS.package:
    os.environ["PYTHONPATH"] = ARGS.package + os.pathsep + os.environ.get("PYTHONPATH", "")
    sys.path.insert(0, ARGS.package)

import numpy as np  # noqa: E402

import common as c  # noqa: E402

STEP = str(HERE / "step.py")


def step_run(dofs: float, solver: str, steps: int, ranks: int = 1, plain: bool = False,
             options: dict | None = None) -> dict:
    """One step.py measurement in a subprocess."""
    args = [STEP, "--dofs", f"{dofs:g}", "--solver", solver, "--steps", str(steps)]
    args += [f"--option={k}={v}" for k, v in (options or {}).items()]
    return c.run_json_subprocess(args + (["--plain"] if plain else []), ranks=ranks)


def fig_ratio(q: bool) -> dict:
    """GSH step against the plain elastodynamics step; later step against the first (LU reuse)."""
    r = step_run(3e4 if q else 1e5, "lu", 14, plain=True)
    return dict(r, ratio=r["later_s"] / r["plain_later_s"], reuse=r["later_s"] / r["first_s"])


def fig_newton(q: bool) -> dict:
    """SNES iterations of the shear scene and the convergence order on a hard start."""
    import newton
    return dict(scene=newton.scene_iterations(), hard_start=newton.convergence_demo())


# (solver, extra options, repetitions): the package default LU, and the fieldsplit path
MPI_VARIANTS = {"lu": ("lu", {}, 3), "fieldsplit": ("fieldsplit", {}, 2)}


def fig_mpi(q: bool) -> dict:
    """Same 2D scene on 1 and 2 ranks; 1- and 2-rank runs alternate, the fastest of each is kept.

    The two runs are separate processes, so the machine's load can change between them; the
    minimum over alternating repetitions is the figure least affected by other processes.
    """
    dofs = 5e4 if q else 2e5
    out = {}
    for name, (solver, options, reps) in MPI_VARIANTS.items():
        runs = {1: [], 2: []}
        for _ in range(1 if q else reps):
            for ranks in (1, 2):
                runs[ranks].append(step_run(dofs, solver, 10, ranks=ranks, options=options))
        one = min(runs[1], key=lambda r: r["later_s"])
        two = min(runs[2], key=lambda r: r["later_s"])
        out[name] = dict(dofs=one["dofs"], one=one, two=two, speedup=one["later_s"] / two["later_s"],
                         speedup_first=one["first_s"] / two["first_s"],
                         later_s_all={k: [r["later_s"] for r in v] for k, v in runs.items()})
    return out


def fig_size(q: bool) -> dict:
    """Time per step from 1e4 to 1e6 DOFs, LU and fieldsplit; fitted exponents; memory per DOF."""
    sizes = [1e4, 3e4, 1e5] if q else [1e4, 3e4, 1e5, 3e5, 1e6]
    out = {}
    for solver in ("lu", "fieldsplit"):
        rows = []
        for n in sizes:
            c.rank0(f"    size {n:.0e} {solver}")
            rows.append(step_run(n, solver, 8))
        N = np.array([r["dofs"] for r in rows], float)
        later = np.array([r["later_s"] for r in rows])
        first = np.array([r["first_s"] for r in rows])
        mem = np.array([r["peak_rss_mb"] for r in rows])
        big = N >= 3e4                       # below that, fixed costs dominate the step
        out[solver] = dict(
            rows=[{k: r[k] for k in ("dofs", "first_s", "later_s", "peak_rss_mb", "ksp_its_per_step",
                                     "setup_s", "mesh_s")} for r in rows],
            exponent_later=float(np.polyfit(np.log(N[big]), np.log(later[big]), 1)[0]),
            exponent_first=float(np.polyfit(np.log(N[big]), np.log(first[big]), 1)[0]),
            memory_per_dof_kb=float((mem[-1] - mem[0]) / (N[-1] - N[0]) * 1024),
            baseline_memory_mb=float(mem[0]))
    return out


def fig_wp(q: bool) -> dict:
    """Wall time to error 1e-6 in the telegraph dispersion, best configuration against BE with P1."""
    import work_precision as wp
    configs = [("be", 1), ("cn", 2), ("bdf2", 2), ("bdf2", 3)] if q else \
        [("be", 1), ("be", 2), ("cn", 1), ("cn", 2), ("cn", 3), ("bdf2", 2), ("bdf2", 3)]
    return wp.figure(configs, levels=6 if q else 9)


def fig_jit(q: bool) -> dict:
    """JIT cold (fresh cache) against warm (same cache, second run)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {"XDG_CACHE_HOME": cache}
        cold = c.run_json_subprocess([str(HERE / "jit_cost.py")], env=env)
        warm = c.run_json_subprocess([str(HERE / "jit_cost.py")], env=env)
    return dict(cold=cold, warm=warm, ratio=cold["scene_2d"]["total_s"] / warm["scene_2d"]["total_s"])


def fig_profile(q: bool) -> dict:
    """cProfile of the hot path."""
    import profile_steps
    return profile_steps.figure(3e4 if q else 1e5)


def fig_lu_package(q: bool) -> dict:
    """PETSc's own LU against MUMPS, serial: the 1D telegraph run and the 2D scene at 3e4 DOFs."""
    import lu_package
    out = dict(telegraph_1d=lu_package.figure())
    runs = {k: [step_run(3e4, "lu", 12, options={"pc_factor_mat_solver_type": k})["later_s"]
                for _ in range(1 if q else 2)] for k in lu_package.PACKAGES}
    out["scene_2d"] = dict(later_s={k: min(v) for k, v in runs.items()},
                           speedup=min(runs["mumps"]) / min(runs["petsc"]))
    return out


FIGURES = dict(ratio=fig_ratio, lu_package=fig_lu_package, newton=fig_newton, mpi=fig_mpi, size=fig_size, wp=fig_wp, jit=fig_jit,
               profile=fig_profile)


def _f(x: float, d: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{d}g}"


def table(res: dict) -> list[tuple[str, str, str, str]]:
    """(figure, target, measured, holds) rows from the results."""
    rows = []
    f = res["figures"]

    def row(name, target, measured, ok):
        rows.append((name, target, measured, "yes" if ok else "**no**"))
    if "ratio" in f:
        r = f["ratio"]
        row(f"step cost per DOF, GSH / plain elastodynamics ({r['dofs']} DOFs, LU)", "<= 1.5",
            f"{_f(r['ratio'])} ({_f(r['later_s'] * 1e3)} ms / {_f(r['plain_later_s'] * 1e3)} ms)",
            r["ratio"] <= 1.5)
        row("later step / first step (factorisation reused)", "<= 0.2",
            f"{_f(r['reuse'])} ({_f(r['later_s'] * 1e3)} ms / {_f(r['first_s'] * 1e3)} ms)", r["reuse"] <= 0.2)
    if "newton" in f:
        s, h = f["newton"]["scene"], f["newton"]["hard_start"]
        row("mean SNES iterations per step, shear scene", "<= 3",
            f"{_f(s['mean_snes_its'])} (max {s['max_snes_its']}, {s['steps']} steps)", s["mean_snes_its"] <= 3)
        row("Newton convergence order (hard start, median)", "quadratic (~2)",
            f"{_f(h['observed_order_median'])}; residuals " + ", ".join(f"{x:.1e}" for x in h["example_residuals"]),
            h["observed_order_median"] >= 1.8)
    if "lu_package" in f:
        lp = f["lu_package"]
        t1, t2 = lp["telegraph_1d"], lp["scene_2d"]
        row("serial LU: MUMPS (default) / PETSc's own LU (-gsh_pc_factor_mat_solver_type petsc), time per step", "(reported)",
            f"1D telegraph ({t1['cells']} cells): {_f(t1['speedup'])} ({_f(t1['per_step_s']['mumps'] * 1e3)} ms / "
            f"{_f(t1['per_step_s']['petsc'] * 1e3)} ms); 2D scene 3e4 DOFs: {_f(t2['speedup'])}", True)
    if "mpi" in f:
        for name, m in f["mpi"].items():
            row(f"MPI speed-up 2 ranks / 1, {name} ({m['dofs']} DOFs, later step)", ">= 1.6",
                f"{_f(m['speedup'])} ({_f(m['one']['later_s'] * 1e3)} ms / {_f(m['two']['later_s'] * 1e3)} ms; "
                f"first step {_f(m['speedup_first'])}; all runs: 1 rank "
                + ", ".join(_f(x * 1e3) for x in m["later_s_all"]["1"]) + " ms, 2 ranks "
                + ", ".join(_f(x * 1e3) for x in m["later_s_all"]["2"]) + " ms)", m["speedup"] >= 1.6)
    if "size" in f:
        for solver, s in f["size"].items():
            lo, hi = s["rows"][0], s["rows"][-1]
            target = "<= 1.2" if solver != "lu" else "(reported)"
            row(f"time per step growth N^p, {solver} ({lo['dofs']}..{hi['dofs']} DOFs)", target,
                f"p = {_f(s['exponent_later'])} (first step p = {_f(s['exponent_first'])}); "
                f"{_f(lo['later_s'] * 1e3)} .. {_f(hi['later_s'] * 1e3)} ms",
                solver == "lu" or s["exponent_later"] <= 1.2)
            row(f"peak memory per DOF, {solver}", "(reported)",
                f"{_f(s['memory_per_dof_kb'])} kB/DOF (+ {_f(s['baseline_memory_mb'])} MB base)", True)
    if "wp" in f:
        w = f["wp"]
        row(f"work precision at error {w['target_error']:g}: BE P1 / best ({w['best']})", ">= 10",
            f"{_f(w['speedup'])} ({_f(w['be_p1_time_s'])} s / {_f(w['best_time_s'])} s"
            f"{', BE extrapolated' if w['be_p1_extrapolated'] else ''}"
            f"{', best extrapolated' if w['best_extrapolated'] else ''})", w["speedup"] >= 10)
    if "jit" in f:
        j = f["jit"]
        for key, label in (("scene_2d", "2D scene built, one step"), ("telegraph", "telegraph scene run")):
            cold, warm = j["cold"][key], j["warm"][key]
            row(f"JIT cold / warm cache, {label}", "(reported); each form once",
                f"{_f(cold['total_s'])} s / {_f(warm['total_s'])} s (JIT {_f(cold['jit_s'])} s / "
                f"{_f(warm['jit_s'])} s); {cold['compilations']} compilations cold, {warm['compilations']} warm, "
                f"{len(cold['compiled_twice'])} twice; {cold['jit_calls']} JIT requests",
                not cold["compiled_twice"] and not warm["compilations"])
    if "profile" in f:
        for key, p in f["profile"].items():
            fr = p["fractions"]
            row(f"profile {key}: share of step time", "(reported)",
                f"{_f(p['per_step_s'] * 1e3)} ms/step: solve {fr['solve']:.0%}, assembly {fr['assembly']:.0%}, "
                f"output {fr['output']:.0%}, Python {fr['python']:.0%}", True)
    return rows


WHY = {
    "MPI speed-up 2 ranks / 1, lu": "a reused-LU step is mostly MUMPS triangular solves, which scale "
    "1.3-1.6x on 2 ranks here (assembly scales); MUMPS ordering and distributed-RHS options gave no "
    "clear gain",
    "MPI speed-up 2 ranks / 1, fieldsplit": "1.2-1.3x in repeated runs: the outer iterations rise from 2 "
    "to 2-3 with two block-Jacobi blocks, and the inner Schur solves are bound by memory bandwidth, "
    "which the two ranks share",
}


def _why(figure: str) -> str:
    """The known reason for a missed target."""
    for key, text in WHY.items():
        if figure.startswith(key):
            return text
    return "see docs/performance.md"


def markdown(res: dict) -> str:
    """results.md."""
    m = res["machine"]
    lines = ["# gsh-dolfinx benchmarks", "",
             f"Run {res['started']} ({'quick' if res['quick'] else 'full'}), {res['wall_s']:.0f} s, on "
             f"{m['nproc']} cores of {m['cpu']}, {m['memory']} RAM ({m['platform']}, PETSc {m['petsc']}). "
             f"Load average {res['load_start'][0]:.1f} at start, {res['load_end'][0]:.1f} at end: "
             "other processes shared the machine, so absolute times are indicative; each figure is a "
             "ratio of two measurements taken in the same run.", "",
             "| figure | target | measured | holds |", "| --- | --- | --- | --- |"]
    rows = table(res)
    lines += [f"| {a} | {b} | {m_} | {h} |" for a, b, m_, h in rows]
    misses = [a for a, _, _, h in rows if h != "yes"]
    if misses:
        lines += ["", "Misses:", ""] + [f"- {a}: {_why(a)}" for a in misses]
    if res.get("errors"):
        lines += ["", "Figures that failed to run:", ""] + [f"- {k}: {v}" for k, v in res["errors"].items()]
    lines += ["", "How each figure is measured, and why a target is missed: docs/performance.md.", ""]
    return "\n".join(lines)


def main() -> None:
    """Run the selected figures and write the results."""
    only = [s for s in ARGS.only.split(",") if s] or list(FIGURES)
    res = dict(started=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), quick=ARGS.quick,
               package=ARGS.package or "repository", machine=c.machine(), load_start=os.getloadavg(),
               figures={}, errors={})
    t0 = time.perf_counter()
    for name in only:
        c.rank0(f"bench: {name}")
        t1 = time.perf_counter()
        try:
            res["figures"][name] = FIGURES[name](ARGS.quick)
        except Exception as err:           # one failing figure must not lose the others
            lines = [ln for ln in str(err).splitlines() if ln.strip()] or [type(err).__name__]
            res["errors"][name] = (lines[0][:200] + (" ... " + lines[-1][:300] if len(lines) > 1 else ""))
            c.rank0(f"  failed: {err}")
        c.rank0(f"  {time.perf_counter() - t1:.0f} s")
    res["wall_s"] = time.perf_counter() - t0
    res["load_end"] = os.getloadavg()
    out = Path(ARGS.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(res, indent=1, default=str) + "\n")
    (out / "results.md").write_text(markdown(res))
    print(markdown(res))


if __name__ == "__main__":
    main()
