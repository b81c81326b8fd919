"""``fibershell bench scale``: Newton iterations against dofs, serial and on 2 ranks.

The scene is the Scordelis–Lo roof (Koiter shell, P3) on ``n x n`` meshes up
to over a million dofs.  Every configuration is a process of its own (under
``mpirun -n R`` for ``R`` ranks, :func:`worker`) that builds and compiles the
scene and times two Newton iterations at full load, as SNES does them:

* **assembly**: residual and Jacobian;
* **linear solve**: for MUMPS the *first* iteration runs the analysis
  (ordering) and the numeric factorisation, a *later* one only the numeric
  factorisation on the same sparsity; for GMRES + ASM the subdomain
  factorisations and the Krylov iterations;
* **peak memory**: resident set size, summed over the ranks.

The first iteration solves the geometrically linear problem (the verified
benchmark value); the second is a Newton iteration of the nonlinear one.
Ranks run with one BLAS thread each (``OPENBLAS_NUM_THREADS=1``), so ``R``
ranks use ``R`` cores and the speed-up is a strong-scaling one.  One more
serial series leaves OpenBLAS its default threads, as a plain serial run has.

Writes ``scale.json``, ``scale.png`` and ``summary.md`` (the tables of docs/scaling.md).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from mpi4py import MPI

from fenics_fibershell.run import postprocess
from fenics_fibershell.studies import verify
from fenics_fibershell.studies.timing import MPIRUN, fresh_mpi_env, machine, say
from fenics_fibershell.run.scene import EDGE_COMPONENTS, load

SCENE = "scordelis_lo.toml"
# n x n cells, P3: 3 (3n + 1)^2 dofs: 7203, 28227, 111747, 444675, 1009200
CELLS = {"full": [16, 32, 64, 128, 193], "quick": [8, 16]}


@dataclass(frozen=True)
class Series:
    """One way to run the meshes: ranks, linear solver, BLAS threads per rank
    (None: OpenBLAS' default), and the largest ``n`` it runs (None: all)."""
    label: str
    ranks: int
    linear_solver: str
    blas_threads: int | None = 1
    largest: int | None = None


SERIES = [Series("serial, MUMPS", 1, "direct"),
          Series("2 ranks, MUMPS", 2, "direct"),
          Series("2 ranks, GMRES + ASM", 2, "iterative"),
          Series("serial, MUMPS, default BLAS threads", 1, "direct", None, largest=128)]


def overrides(cells: int, linear_solver: str) -> dict:
    """The Scordelis–Lo scene on ``cells x cells`` with ``linear_solver``."""
    return {"geometry.cells": [cells, cells], "solver.linear_solver": linear_solver}


def worker(scene_path, json_path, scene_overrides=None, comm=MPI.COMM_WORLD) -> dict:
    """Time two Newton iterations of the scene at ``t = 1`` in this process (every
    rank of ``comm`` takes part) and write them to ``json_path`` (rank 0).

    Each is :func:`solver.newton_iteration` with the scene's linear solver in
    its production settings; the point outputs are read after the first (from
    the reference state with zero boundary values: the geometrically linear
    solution)."""
    from fenics_fibershell import compat
    from fenics_fibershell.solvers import solver
    from fenics_fibershell.run.simulation import Simulation, peak_memory_mib
    start = time.perf_counter()
    scene = load(scene_path, scene_overrides)
    sim = Simulation(scene, comm, log=lambda m: None)
    p = sim.model.problem
    p.compile()
    setup_s = time.perf_counter() - start
    p.t.value = 1.0
    p.update_boundary_values()
    x = compat.petsc_vector(p.state).copy()
    compat.set_bc_values(x, p.bcs)
    linear = solver.LinearSolver(comm, scene["solver"]["linear_solver"])
    iterations, outputs = [], {}
    for k in range(2):
        iterations.append(solver.newton_iteration(p, x, linear))   # MUMPS: analysis in the first only
        if k == 0:
            compat.assign_vector(p.state, x)
            u = p.displacement()
            for r in scene["output"]["point"]:
                outputs[r["name"]] = float(compat.point_value(u, r["point"])[EDGE_COMPONENTS[r["component"]]])
    linear.close()
    result = {"dofs": p.num_dofs, "ranks": comm.size, "setup_s": setup_s, "jit_s": p.timings.jit,
              "iterations": iterations, "outputs": outputs, "peak_memory_mib": peak_memory_mib(comm)}
    postprocess.write_json(json_path, result, comm)
    return result


def measure(series: Series, cells: int, workdir: Path) -> dict:
    """Run one configuration in processes of its own; its iterations and memory."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    if series.blas_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = str(series.blas_threads)
    out = workdir / "iterations.json"
    command = [sys.executable, "-m", "fenics_fibershell.studies.scaling", str(verify.BENCHMARKS / SCENE), str(out),
               json.dumps(overrides(cells, series.linear_solver))]
    if series.ranks > 1:
        command = [*MPIRUN, str(series.ranks), *command]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=fresh_mpi_env(env))
    row = {**asdict(series), "cells": cells, "wall_s": time.perf_counter() - start}
    if done.returncode != 0 or not out.is_file():   # e.g. out of memory: a row of its own, the study goes on
        return {**row, "status": "failed", "message": f"exit code {done.returncode}: {done.stderr[-800:]}"}
    result = json.loads(out.read_text())
    first, later = result["iterations"]
    row.update(status="ok", dofs=result["dofs"], setup_s=result["setup_s"], jit_s=result["jit_s"],
               first_assembly_s=first["assembly_s"], first_solve_s=first["solve_s"],
               assembly_s=later["assembly_s"], solve_s=later["solve_s"],
               krylov_iterations=[first["krylov_iterations"], later["krylov_iterations"]],
               peak_memory_mib=result["peak_memory_mib"]["total"],
               peak_memory_max_rank_mib=result["peak_memory_mib"]["max_rank"],
               w_free_edge=result["outputs"]["w_free_edge"])
    row["first_iteration_s"] = row["first_assembly_s"] + row["first_solve_s"]
    row["iteration_s"] = row["assembly_s"] + row["solve_s"]
    return row


def speedups(rows, base="serial, MUMPS", parallel="2 ranks, MUMPS") -> list:
    """Per mesh: serial over parallel seconds, for a later Newton iteration (and its
    assembly and linear solve) and for the first."""
    by = {(r["label"], r["cells"]): r for r in rows if r["status"] == "ok"}
    out = []
    for cells in dict.fromkeys(r["cells"] for r in rows):
        s, p = by.get((base, cells)), by.get((parallel, cells))
        if s and p:
            out.append({"cells": cells, "dofs": s["dofs"], "iteration": s["iteration_s"] / p["iteration_s"],
                        "assembly": s["assembly_s"] / p["assembly_s"], "solve": s["solve_s"] / p["solve_s"],
                        "first_iteration": s["first_iteration_s"] / p["first_iteration_s"]})
    return out


def agreement(rows, linear_solver=None) -> float:
    """Largest relative spread of the computed deflection between series on one
    mesh (those with ``linear_solver``, or all)."""
    spread = 0.0
    for cells in dict.fromkeys(r["cells"] for r in rows):
        w = [r["w_free_edge"] for r in rows if r["cells"] == cells and r["status"] == "ok"
             and linear_solver in (None, r["linear_solver"])]
        if len(w) > 1:
            spread = max(spread, (max(w) - min(w)) / abs(max(w, key=abs)))
    return spread


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax_it, ax_split, ax_mem) = plt.subplots(1, 3, figsize=(15, 4.3))
    for k, label in enumerate(dict.fromkeys(r["label"] for r in rows)):
        pts = [r for r in rows if r["label"] == label and r["status"] == "ok"]
        d = [r["dofs"] for r in pts]
        colour = f"C{k}"
        ax_it.loglog(d, [r["iteration_s"] for r in pts], "o-", color=colour, label=label)
        ax_it.loglog(d, [r["first_iteration_s"] for r in pts], "x:", color=colour, alpha=0.6)
        ax_mem.loglog(d, [r["peak_memory_mib"] / 1024 for r in pts], "o-", color=colour, label=label)
        if label in ("serial, MUMPS", "2 ranks, MUMPS"):
            ax_split.loglog(d, [r["assembly_s"] for r in pts], "s--", color=colour, label=f"{label}: assembly")
            ax_split.loglog(d, [r["solve_s"] for r in pts], "^:", color=colour, label=f"{label}: linear solve")
    ax_it.set_title("Newton iteration (o later, x first)")
    ax_split.set_title("later Newton iteration: assembly and linear solve")
    ax_mem.set_title("peak memory, all ranks")
    postprocess.save_dofs_figure(fig, [ax_it, ax_split, ax_mem], path, ["seconds", "seconds", "GiB"])


def summary_markdown(doc) -> str:
    rows = doc["runs"]
    by = {(r["label"], r["cells"]): r for r in rows}
    labels = list(dict.fromkeys(r["label"] for r in rows))
    lines = [f"Measured {doc['date']} on {doc['machine']} (`{doc['command']}`, {doc['wall_s']:.0f} s).", "",
             "Seconds per later Newton iteration = assembly + linear solve [first iteration], and peak memory "
             "(GiB, all ranks):", "",
             "| cells | dofs | " + " | ".join(labels) + " |",
             "|---:|---:|" + "---|" * len(labels)]
    for cells in dict.fromkeys(r["cells"] for r in rows):
        cols, dofs = [], 3 * (3 * cells + 1) ** 2      # P3
        for label in labels:
            r = by.get((label, cells))
            if r is None or r["status"] != "ok":
                cols.append(r["status"] if r else "not run")
                continue
            krylov = f", Krylov its {r['krylov_iterations'][0]}/{r['krylov_iterations'][1]}" \
                if r["linear_solver"] == "iterative" else ""
            cols.append(f"{r['iteration_s']:.2f} = {r['assembly_s']:.2f} + {r['solve_s']:.2f} "
                        f"[{r['first_iteration_s']:.2f}] ({r['peak_memory_mib'] / 1024:.2f} GiB{krylov})")
        lines.append(f"| {cells} x {cells} | {dofs} | " + " | ".join(cols) + " |")
    lines += ["", "Speed-up on 2 ranks (MUMPS, one BLAS thread per rank):", "",
              "| dofs | later Newton iteration | its assembly | its linear solve | first iteration |",
              "|---:|---:|---:|---:|---:|"]
    lines += [f"| {s['dofs']} | {s['iteration']:.2f} | {s['assembly']:.2f} | {s['solve']:.2f} | "
              f"{s['first_iteration']:.2f} |" for s in doc["speedup"]]
    lines += ["", f"Largest relative spread of the free-edge deflection between series on one mesh: "
              f"{doc['agreement']:.1e}; between the MUMPS series: {doc['agreement_direct']:.1e}."]
    return "\n".join(lines) + "\n"


def scale(out: Path, quick=False, log=say, cells=None, series=None) -> dict:
    """Run every series on every mesh (``cells``, ``series`` narrow it); write JSON, plot, summary to ``out``."""
    cells = cells or CELLS["quick" if quick else "full"]
    series = series or SERIES
    rows, started = [], time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fibershell-scale-") as tmp:
        for n in cells:
            for s in series:
                if s.largest is not None and n > s.largest:
                    continue
                work = Path(tmp) / f"{s.ranks}-{s.linear_solver}-{s.blas_threads}-{n}"
                work.mkdir()
                row = measure(s, n, work)
                rows.append(row)
                said = (f"later Newton iteration {row['iteration_s']:.2f} s (assembly {row['assembly_s']:.2f}, "
                        f"solve {row['solve_s']:.2f}), first {row['first_iteration_s']:.2f} s, "
                        f"peak memory {row['peak_memory_mib'] / 1024:.2f} GiB" if row["status"] == "ok"
                        else row["message"])
                log(f"[{time.perf_counter() - started:6.0f} s] {s.label}, {n} x {n} cells: {row['status']}, {said}")
    doc = {"date": time.strftime("%Y-%m-%d"), "machine": machine(),
           "command": "fibershell bench scale" + (" --quick" if quick else ""), "scene": SCENE,
           "runs": rows, "speedup": speedups(rows), "agreement": agreement(rows),
           "agreement_direct": agreement(rows, "direct"),
           "wall_s": time.perf_counter() - started}
    with postprocess.atomic_directory(out, MPI.COMM_SELF) as staging:
        (staging / "scale.json").write_text(json.dumps(doc, indent=1))
        plot(rows, staging / "scale.png")
        (staging / "summary.md").write_text(summary_markdown(doc))
    return doc


if __name__ == "__main__":          # one configuration: python -m fenics_fibershell.studies.scaling SCENE JSON
    worker(sys.argv[1], sys.argv[2], json.loads(sys.argv[3]))
