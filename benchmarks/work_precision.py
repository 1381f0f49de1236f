"""Work precision of the telegraph dispersion: wall time to reach a target error in omega.

One underdamped standing mode (q = 2 pi/L, T_a = 1e-3) is run by the telegraph scene's own
measure_modes for each integrator and degree, refining h and dt together (cells 4 * 2^l,
25 * 2^l steps per period). The time to reach the target error is read off a log-log line
through the two runs that bracket it, or extrapolated when none of them reaches it (backward
Euler: first order, it would need millions of steps); see time_to_reach.
"""

from __future__ import annotations

import dataclasses
import math

import common  # noqa: F401  (paths, quiet JIT)
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.scenes import telegraph


def runs(integrator: str, degree: int, levels: int) -> list[dict]:
    """Error and stepping wall time of one configuration at each refinement level."""
    p = Parameters()
    rows = []
    for level in range(levels):
        o = dataclasses.replace(telegraph.Options(), temperatures="1e-3", modes="2", degree=degree,
                                integrator=integrator, cells=4 * 2**level,
                                steps_per_period=25.0 * 2**level, periods=2.0, pulse=False)
        (r,) = telegraph.measure_modes(o, p, log=lambda *a: None)
        rows.append(dict(level=level, cells=o.cells, steps=r["steps"], error=r["rel_error"],
                         wall_time_s=r["wall_time_s"]))
    return rows


ORDER = {"be": 1, "cn": 2, "bdf2": 2}


def time_to_reach(rows: list[dict], target: float, order: int) -> tuple[float, bool]:
    """(wall time at the target error, whether it was extrapolated) on a log-log line.

    Beyond the finest run two extrapolations are possible: along the refinement path (h and dt
    together, the cost growing as fitted), or refining dt only at the finest mesh (time error
    ~ dt^order, cost ~ steps); the cheaper is taken, which favours the configuration extrapolated.
    """
    pts = sorted(((r["wall_time_s"], r["error"]) for r in rows), key=lambda x: x[0])
    for (t0, e0), (t1, e1) in zip(pts, pts[1:]):
        if e0 > target >= e1:
            s = math.log(t1 / t0) / math.log(e1 / e0)
            return t0 * (target / e0) ** s, False
    (t0, e0), (t1, e1) = pts[-2], pts[-1]
    if e1 <= target:
        return t1, False
    path = t1 * (target / e1) ** (math.log(t1 / t0) / math.log(e1 / e0)) if e1 < e0 else math.inf
    dt_only = t1 * (e1 / target) ** (1.0 / order)
    return min(path, dt_only), True


def figure(configs: list[tuple[str, int]], levels: int, target: float = 1e-6) -> dict:
    """Runs of every configuration, its time at the target, and the best against BE with P1."""
    table = []
    for integrator, degree in configs:
        rows = runs(integrator, degree, levels)
        t, extrapolated = time_to_reach(rows, target, ORDER[integrator])
        table.append(dict(integrator=integrator, degree=degree, runs=rows, time_at_target_s=t,
                          extrapolated=extrapolated, best_error=min(r["error"] for r in rows)))
    be = next(r for r in table if (r["integrator"], r["degree"]) == ("be", 1))
    best = min(table, key=lambda r: r["time_at_target_s"])
    return dict(target_error=target, configs=table, best=f"{best['integrator']} P{best['degree']}",
                best_time_s=best["time_at_target_s"], best_extrapolated=best["extrapolated"],
                be_p1_time_s=be["time_at_target_s"],
                be_p1_extrapolated=be["extrapolated"],
                speedup=be["time_at_target_s"] / best["time_at_target_s"])


if __name__ == "__main__":
    import json
    print(json.dumps(figure([("be", 1), ("cn", 2), ("bdf2", 2), ("cn", 3)], levels=4), default=str))
