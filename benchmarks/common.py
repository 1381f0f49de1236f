"""Shared pieces of the benchmarks: the 2D linear GSH scene, its plain-elastodynamics twin, timers.

The 2D scene is the telegraph scene in a plane: v_x, v_y (P_k) and the three in-plane
deviatoric strain components u*_xy, u*_(xx-yy), u*_(2zz-xx-yy) (DG_(k-1)) are solved;
Delta, T_g = T_a and rho are held, so the GSH residual is linear (softening and shear
relaxation act). The twin solves plain linear elastodynamics in velocity-stress form on
the same mesh, in the same mixed space, with the same solver and scheme.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:      # appended: a PYTHONPATH copy of the package (A/B runs) wins
    sys.path.append(str(ROOT))

import geometry  # noqa: E402
from gsh_dolfinx import theory as th  # noqa: E402
from gsh_dolfinx.compat import quiet_jit  # noqa: E402
from gsh_dolfinx.model import Fields, GSHModel, ModelSpec, VelocityBC  # noqa: E402
from gsh_dolfinx.nonlinear import NonlinearSolver  # noqa: E402
from gsh_dolfinx.params import Parameters  # noqa: E402
from gsh_dolfinx.timeint import TimeStepper, scheme  # noqa: E402

quiet_jit()

FIELDS_2D = Fields(velocity=("x", "y"), shear=("xy", "xx-yy", "2zz-xx-yy"))
TERMS_2D = frozenset({"softening", "shear_relaxation"})
PRESSURE = 5e4          # isotropic prestress [Pa], as in the telegraph scene
T_AMBIENT = 1e-3        # ambient T_g (dimensionless): underdamped waves
WIDTH, HEIGHT = 2.0, 1.0
# DOFs per triangle of P2^2 x DG1^3 on a gmsh mesh (about 2 P2 nodes per cell): 4 + 9
DOFS_PER_CELL = {1: 2 * 0.5 + 3, 2: 2 * 2.0 + 9, 3: 2 * 4.5 + 18}

LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def rank0(*args) -> None:
    """print on rank 0, flushed."""
    if MPI.COMM_WORLD.rank == 0:
        print(*args, flush=True)


def mesh_size_for(dofs: float, degree: int = 2) -> float:
    """gmsh element size giving about `dofs` unknowns on the WIDTH x HEIGHT rectangle."""
    cells = dofs / DOFS_PER_CELL[degree]
    # calibrated on gmsh 4.8 frontal meshes of this rectangle (P2/DG1: 2.04x the naive count)
    return float(np.sqrt(1.15 * WIDTH * HEIGHT / cells) * 1.43)


def material() -> tuple[Parameters, float, float]:
    """(parameters, Delta0, shear wave speed c) of the benchmark medium."""
    p = Parameters()
    Delta0 = th.isotropic_compression(PRESSURE, p.rho_ref, p)
    return p, Delta0, th.telegraph_speed(Delta0, T_AMBIENT, p.rho_ref, p)


def mesh_2d(dofs: float, degree: int = 2, comm=MPI.COMM_WORLD):
    """gmsh rectangle sized for about `dofs` unknowns; (mesh, facet_tags, h)."""
    h = mesh_size_for(dofs, degree)
    mesh, _, facets = geometry.rectangle(comm, WIDTH, HEIGHT, h)
    return mesh, facets, h


def bump(x: np.ndarray) -> np.ndarray:
    """Initial shear strain: a smooth bump in u*_xy, the other components zero."""
    r2 = (x[0] - 0.5 * WIDTH) ** 2 + (x[1] - 0.5 * HEIGHT) ** 2
    out = np.zeros((3, x.shape[1]))
    out[0] = 1e-6 * np.exp(-r2 / 0.05**2)
    return out


def gsh_model_2d(mesh, facets, degree: int = 2, integrator: str = "bdf2") -> GSHModel:
    """The 2D linear GSH scene (telegraph in a plane) in a closed box: v = 0 on all four sides.

    The box is closed because the isotropic prestress P_Delta would push a free side outwards
    (nothing balances it there) and, Delta being held, the shear strain that the expansion
    builds up grows past the Coulomb yield limit, where the energy is no longer convex.
    """
    p, Delta0, _ = material()
    bcs = [VelocityBC(c, geometry.BOUNDARY[side]) for c in ("x", "y")
           for side in ("left", "right", "bottom", "top")]
    spec = ModelSpec(mesh=mesh, facet_tags=facets, fields=FIELDS_2D, terms=TERMS_2D, params=p,
                     rho0=p.rho_ref, Delta0=Delta0, T_a=T_AMBIENT, degree=degree, shear0=bump,
                     velocity_bcs=bcs)
    s = scheme(integrator)
    model = GSHModel(spec, s.uses_old_flux, s.uses_history)
    model.initial_state()
    return model


def stable_dt(h: float, cfl: float = 0.5) -> float:
    """Time step at a fixed Courant number c dt / h (accuracy, not stability, sets it)."""
    return cfl * h / material()[2]


def gsh_stepper(model: GSHModel, options: dict, integrator: str = "bdf2") -> TimeStepper:
    """A TimeStepper on the model with the given solver options."""
    return TimeStepper(model, scheme(integrator), solver_options=dict(options), progress=False)


class PlainElastodynamics:
    """Linear elastodynamics in velocity-stress form in the GSH scene's space, solved with its solver.

    rho d_t v . w + int s : grad w = 0,  d_t s_k = 2 G (dev sym grad v) : B_k  (tension positive),
    s = sum_k s_k B_k with the same three in-plane deviatoric basis tensors; BDF2 with constant dt.
    """

    def __init__(self, model: GSHModel, dt: float, options: dict):
        p, Delta0, c = material()
        rho = p.rho_ref
        G = rho * c**2          # same shear wave speed as the GSH scene: c^2 = G / rho
        W = model.W
        self.w, self.w1, self.w2 = fem.Function(W), fem.Function(W), fem.Function(W)
        self.w.x.array[:] = model.w.x.array
        self.w1.x.array[:] = model.w.x.array
        self.w2.x.array[:] = model.w.x.array
        v, s = ufl.split(self.w)
        v1, s1 = ufl.split(self.w1)
        v2, s2 = ufl.split(self.w2)
        wv, ws = ufl.TestFunctions(W)
        r2 = np.sqrt(2.0)
        basis = [ufl.as_matrix([[0, 1 / r2], [1 / r2, 0]]), ufl.as_matrix([[1 / r2, 0], [0, -1 / r2]]),
                 ufl.as_matrix([[-1 / np.sqrt(6.0), 0], [0, -1 / np.sqrt(6.0)]])]
        k = fem.Constant(model.mesh, 1.5 / dt), fem.Constant(model.mesh, -2.0 / dt), \
            fem.Constant(model.mesh, 0.5 / dt)       # BDF2, constant dt

        def rate(a, b, c_):
            return k[0] * a + k[1] * b + k[2] * c_
        vdot, sdot = rate(v, v1, v2), rate(s, s1, s2)
        stress = sum(s[i] * basis[i] for i in range(3))
        shear_rate = ufl.dev(ufl.sym(ufl.grad(v)))
        F = rho * ufl.inner(vdot, wv) * ufl.dx + ufl.inner(stress, ufl.grad(wv)) * ufl.dx
        F += sum((sdot[i] - 2 * G * ufl.inner(shear_rate, basis[i])) * ws[i] for i in range(3)) * ufl.dx
        self.bcs = model.bcs    # v = 0 on the same facets of the same space
        self.solver = NonlinearSolver(F, ufl.derivative(F, self.w), self.w, self.bcs, True, options)

    def step(self) -> None:
        """One BDF2 step: a single linear solve with the factorisation kept."""
        stats = self.solver.solve()
        if not stats.converged:
            raise RuntimeError(f"plain elastodynamics step failed (reason {stats.reason})")
        self.w2.x.array[:] = self.w1.x.array
        self.w1.x.array[:] = self.w.x.array


def peak_rss_mb() -> float:
    """Peak resident memory of this process [MB] (Linux ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def dofs_of(W) -> int:
    """Global number of unknowns of a (mixed) space."""
    im = W.dofmap.index_map
    return im.size_global * W.dofmap.index_map_bs


def machine() -> dict:
    """Which machine ran the benchmarks."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = f"{int(line.split()[1]) / 1024**2:.1f} GB"
    except OSError:
        pass
    return dict(nproc=os.cpu_count(), cpu=cpu, memory=mem, platform=platform.platform(),
                python=platform.python_version(), petsc=".".join(map(str, PETSc.Sys.getVersion())))


def run_json_subprocess(args: list[str], ranks: int = 1, env: dict | None = None,
                        timeout: float = 1800) -> dict:
    """Run a benchmark script (optionally under mpirun) that prints one JSON line last."""
    cmd = [sys.executable] + args
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), "--oversubscribe", "--bind-to", "none"] + cmd
    e = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
             OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
             PYTHONPATH=os.pathsep.join(filter(None, [os.environ.get("PYTHONPATH", ""), str(ROOT)])))
    e.update(env or {})
    res = subprocess.run(cmd, capture_output=True, text=True, env=e, timeout=timeout, cwd=ROOT)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(args)} failed ({res.returncode}):\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    return json.loads(lines[-1])


# Schur complement on the velocity: the strain block is cell-local (DG), so ILU(0) of it is its
# exact LU; the Schur complement S = A_vv - A_vs A_ss^-1 A_sv, approximated by
# A_vv - A_vs diag(A_ss)^-1 A_sv (selfp), is a mass-plus-dt^2-stiffness matrix on P_k: at a fixed
# Courant number it is mass dominated and GMRES with ILU(0) solves it in a few iterations
# (measured faster than hypre or GAMG V-cycles here, whose setup and cycles cost more).
FIELDSPLIT = {"ksp_type": "fgmres", "ksp_rtol": 1e-10, "ksp_atol": 1e-30, "ksp_max_it": 200,
              "pc_type": "fieldsplit", "pc_fieldsplit_type": "schur",
              "pc_fieldsplit_schur_fact_type": "full", "pc_fieldsplit_schur_precondition": "selfp",
              "fieldsplit_s_ksp_type": "preonly", "fieldsplit_s_pc_type": "bjacobi",
              "fieldsplit_s_sub_pc_type": "ilu",
              "fieldsplit_v_ksp_type": "gmres", "fieldsplit_v_ksp_rtol": 1e-5, "fieldsplit_v_pc_type": "bjacobi",
              "fieldsplit_v_sub_pc_type": "ilu"}


def global_options(options: dict) -> None:
    """Put solver options in PETSc's database under gsh_ for the whole process.

    NonlinearSolver removes the options it inserts right after setFromOptions, before PETSc
    reads the sub-solver options at setup (fieldsplit_*, sub_pc_type, MUMPS ICNTL); options
    already in the database are left there, so this is how the benchmarks pass them.
    """
    opts = PETSc.Options()
    for key, value in options.items():
        opts["gsh_" + key] = value


def block_index_sets(model: GSHModel) -> list[tuple[str, PETSc.IS]]:
    """Global PETSc index sets of the strain ('s') and velocity ('v') blocks, strain first."""
    W = model.W
    im, bs = W.dofmap.index_map, W.dofmap.index_map_bs
    n_owned = im.size_local * bs
    offset = im.local_range[0] * bs
    out = []
    for name, block in (("s", model.block("strain")), ("v", model.block("v"))):
        _, dofs = W.sub(block).collapse()
        dofs = np.asarray(dofs, dtype=np.int32)
        owned = dofs[dofs < n_owned]
        out.append((name, PETSc.IS().createGeneral(np.sort(owned + offset).astype(PETSc.IntType),
                                                   comm=model.mesh.comm)))
    return out


def use_fieldsplit(solver, model: GSHModel) -> None:
    """Give the solver's fieldsplit preconditioner the strain and velocity blocks."""
    pc = solver.snes.getKSP().getPC()
    pc.setFieldSplitIS(*block_index_sets(model))
