"""Stopwatches shared by the studies: the best of a few calls, one Newton
iteration against one LU factorisation, the machine's name, and ``mpirun`` for
a study that starts processes of its own."""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

from fenics_fibershell import compat
from fenics_fibershell.solvers import solver


def clock(f, repeat=3) -> float:
    """Best wall time of ``repeat`` calls of ``f`` (seconds)."""
    best = math.inf
    for _ in range(repeat):
        start = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - start)
    return best


def say(message):
    print(message, flush=True)


def machine() -> str:
    """Core count and CPU model of this machine."""
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), "unknown CPU")
    return f"{os.cpu_count()} cores, {cpu}"


MPIRUN = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n"]


def fresh_mpi_env(env=None) -> dict:
    """``env`` (default: this process's) without the variables of a running MPI job,
    so that an ``mpirun`` started from inside one begins a job of its own."""
    return {k: v for k, v in (os.environ if env is None else env).items()
            if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}


def newton_iteration_cost(p) -> dict:
    """Compile problem ``p``, set ``t = 1`` and time one Newton iteration
    (:func:`solver.newton_iteration`: assemble F and J, numeric refactorisation,
    solve) against one full LU factorisation (analysis and numeric, MUMPS) of the
    same Jacobian, both with the production settings of
    ``solver.LINEAR_SOLVERS["direct"]``; best of three, seconds."""
    p.compile()
    p.t.value = 1.0
    p.update_boundary_values()
    x = compat.petsc_vector(p.state)

    def assemble():
        solver.assemble_residual(p, x)
        solver.assemble_jacobian(p)
    assembly = clock(assemble)

    def fresh_lu():
        lu = solver.LinearSolver(p.mesh.comm, "direct")
        lu.factor(p.A)
        return lu
    lu_s = clock(lambda: fresh_lu().close())
    lu = fresh_lu()                # later factorisations on this one are numeric only, as in SNES
    iteration = clock(lambda: solver.newton_iteration(p, x.copy(), lu))
    lu.close()
    return {"degree": p.degree, "dofs": p.num_dofs, "assembly_s": assembly, "lu_s": lu_s,
            "refactor_solve_s": iteration - assembly, "iteration_s": iteration, "iteration_over_lu": iteration / lu_s}
