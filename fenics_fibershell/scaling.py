"""``fibershell bench scale``: one Newton iteration against dofs, serial and on 2 ranks.

The scene is the Scordelis–Lo roof (Koiter shell, P3, geometrically linear:
exactly one Newton iteration) on ``n x n`` meshes up to over a million dofs.
Every configuration is one whole ``fibershell run`` process, under
``mpirun -n R`` for ``R`` ranks, so the numbers are the code's own timers
from ``result.json``:

* **assembly**: residual and Jacobian (the SNES callbacks);
* **solve**: the linear solve: for MUMPS analysis (ordering), numeric
  factorisation and triangular solves; for GMRES + ASM the subdomain
  factorisations and the Krylov iterations;
* **peak memory**: resident set size, summed over the ranks.

Ranks run with one BLAS thread each (``OPENBLAS_NUM_THREADS=1``), so ``R``
ranks use ``R`` cores and the speed-up is a strong-scaling one.  One more
serial series leaves OpenBLAS its default threads, as a plain serial run has.

Later Newton iterations of a nonlinear scene reuse the MUMPS analysis of the
first (same sparsity), so the iteration timed here, the first, is the dearest.

Writes ``scale.json``, ``scale.png`` and ``summary.md`` (the tables of docs/scaling.md).
"""
from __future__ import annotations

import json
import os
import re
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from mpi4py import MPI

from . import postprocess, verify
from .bench import machine, run_process, say

SCENE = "scordelis_lo.toml"
# n x n cells, P3: 3 (3n + 1)^2 dofs: 7203, 28227, 111747, 444675, 1009200
CELLS = {"full": [16, 32, 64, 128, 193], "quick": [8, 16]}


@dataclass(frozen=True)
class Series:
    """One way to run every mesh: ranks, linear solver, BLAS threads per rank (None: OpenBLAS' default)."""
    label: str
    ranks: int
    linear_solver: str
    blas_threads: int | None = 1


SERIES = [Series("serial, MUMPS", 1, "direct"),
          Series("2 ranks, MUMPS", 2, "direct"),
          Series("2 ranks, GMRES + ASM", 2, "iterative"),
          Series("serial, MUMPS, default BLAS threads", 1, "direct", None)]


def scene_text(cells: int, linear_solver: str) -> str:
    """The Scordelis–Lo scene on ``cells x cells`` with ``linear_solver``."""
    text = (verify.BENCHMARKS / SCENE).read_text()
    text, n = re.subn(r"^cells = \[8, 8\]$", f"cells = [{cells}, {cells}]", text, flags=re.M)
    text, m = re.subn(r"^linear = true$", f'linear = true\nlinear_solver = "{linear_solver}"\nmax_cuts = 0',
                      text, flags=re.M)
    assert n == m == 1, "the scene's mesh or solver line changed"
    return text


def measure(series: Series, cells: int, workdir: Path) -> dict:
    """Run one configuration; its timings per Newton iteration and its memory."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    if series.blas_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = str(series.blas_threads)
    try:
        result, wall = run_process(scene_text(cells, series.linear_solver), workdir, env=env, ranks=series.ranks)
    except RuntimeError as crash:      # e.g. killed out of memory: a row of its own, the study goes on
        return {**asdict(series), "cells": cells, "dofs": 3 * (3 * cells + 1) ** 2,   # P3
                "status": "crashed", "message": str(crash)[-500:]}
    t = result["timings_s"]
    iterations = sum(result["newton_iterations"]) or 1
    row = {**asdict(series), "cells": cells, "dofs": result["dofs"], "status": result["status"],
           "newton_iterations": sum(result["newton_iterations"]),
           "krylov_iterations": sum(result["linear_iterations"]),
           "assembly_s": t["assembly"] / iterations, "solve_s": t["linear_solve"] / iterations,
           "mesh_s": t["mesh"], "jit_s": t["jit"], "wall_s": wall,
           "peak_memory_mib": result["peak_memory_mib"]["total"],
           "peak_memory_max_rank_mib": result["peak_memory_mib"]["max_rank"],
           "w_free_edge": result["outputs"]["w_free_edge"]}
    row["iteration_s"] = row["assembly_s"] + row["solve_s"]
    return row


def speedups(rows, base="serial, MUMPS", parallel="2 ranks, MUMPS") -> list:
    """Per mesh: serial over parallel seconds per Newton iteration, total, assembly and solve."""
    by = {(r["label"], r["cells"]): r for r in rows if r["status"] == "ok"}
    out = []
    for cells in dict.fromkeys(r["cells"] for r in rows):
        s, p = by.get((base, cells)), by.get((parallel, cells))
        if s and p:
            out.append({"cells": cells, "dofs": s["dofs"], "iteration": s["iteration_s"] / p["iteration_s"],
                        "assembly": s["assembly_s"] / p["assembly_s"], "solve": s["solve_s"] / p["solve_s"]})
    return out


def agreement(rows) -> float:
    """Largest relative spread of the computed deflection between series on one mesh."""
    spread = 0.0
    for cells in dict.fromkeys(r["cells"] for r in rows):
        w = [r["w_free_edge"] for r in rows if r["cells"] == cells and r["status"] == "ok"]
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
        ax_mem.loglog(d, [r["peak_memory_mib"] / 1024 for r in pts], "o-", color=colour, label=label)
        if label in ("serial, MUMPS", "2 ranks, MUMPS"):
            ax_split.loglog(d, [r["assembly_s"] for r in pts], "s--", color=colour, label=f"{label}: assembly")
            ax_split.loglog(d, [r["solve_s"] for r in pts], "^:", color=colour, label=f"{label}: linear solve")
    ax_it.set_title("one Newton iteration (assembly + linear solve)")
    ax_split.set_title("assembly and linear solve")
    ax_mem.set_title("peak memory, all ranks")
    for ax in (ax_it, ax_split):
        ax.set_ylabel("seconds")
    ax_mem.set_ylabel("GiB")
    for ax in (ax_it, ax_split, ax_mem):
        ax.set_xlabel("dofs")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, path)
    plt.close(fig)


def summary_markdown(doc) -> str:
    rows = doc["runs"]
    by = {(r["label"], r["cells"]): r for r in rows}
    labels = list(dict.fromkeys(r["label"] for r in rows))
    lines = [f"Measured {doc['date']} on {doc['machine']} (`{doc['command']}`, {doc['wall_s']:.0f} s).", "",
             "Seconds per Newton iteration, assembly + linear solve, and peak memory (GiB, all ranks):", "",
             "| cells | dofs | " + " | ".join(labels) + " |",
             "|---:|---:|" + "---|" * len(labels)]
    for cells in dict.fromkeys(r["cells"] for r in rows):
        cols = []
        for label in labels:
            r = by.get((label, cells))
            if r is None or r["status"] != "ok":
                cols.append(r["status"] if r else "")
                continue
            krylov = f", {r['krylov_iterations']} Krylov its" if r["linear_solver"] == "iterative" else ""
            cols.append(f"{r['iteration_s']:.2f} = {r['assembly_s']:.2f} + {r['solve_s']:.2f}"
                        f" ({r['peak_memory_mib'] / 1024:.2f} GiB{krylov})")
        dofs = next(r["dofs"] for r in rows if r["cells"] == cells)
        lines.append(f"| {cells} x {cells} | {dofs} | " + " | ".join(cols) + " |")
    lines += ["", "Speed-up on 2 ranks (MUMPS, one BLAS thread per rank):", "",
              "| dofs | Newton iteration | assembly | linear solve |", "|---:|---:|---:|---:|"]
    lines += [f"| {s['dofs']} | {s['iteration']:.2f} | {s['assembly']:.2f} | {s['solve']:.2f} |"
              for s in doc["speedup"]]
    lines += ["", f"Largest relative spread of the free-edge deflection between series on one mesh: "
              f"{doc['agreement']:.1e}."]
    return "\n".join(lines) + "\n"


def scale(out: Path, quick=False, log=say, cells=None, series=None) -> dict:
    """Run every series on every mesh (``cells``, ``series`` narrow it); write JSON, plot, summary to ``out``."""
    cells = cells or CELLS["quick" if quick else "full"]
    series = series or SERIES
    rows, started = [], time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fibershell-scale-") as tmp:
        for n in cells:
            for s in series:
                work = Path(tmp) / f"{s.ranks}-{s.linear_solver}-{s.blas_threads}-{n}"
                work.mkdir()
                row = measure(s, n, work)
                rows.append(row)
                said = (f"Newton iteration {row['iteration_s']:.2f} s (assembly {row['assembly_s']:.2f}, "
                        f"solve {row['solve_s']:.2f}), peak memory {row['peak_memory_mib'] / 1024:.2f} GiB"
                        if "iteration_s" in row else row["message"])
                log(f"[{time.perf_counter() - started:6.0f} s] {s.label}, {row['dofs']} dofs: {row['status']}, {said}")
    doc = {"date": time.strftime("%Y-%m-%d"), "machine": machine(),
           "command": "fibershell bench scale" + (" --quick" if quick else ""), "scene": SCENE,
           "runs": rows, "speedup": speedups(rows), "agreement": agreement(rows),
           "wall_s": time.perf_counter() - started}
    with postprocess.atomic_directory(out, MPI.COMM_SELF) as staging:
        (staging / "scale.json").write_text(json.dumps(doc, indent=1))
        plot(rows, staging / "scale.png")
        (staging / "summary.md").write_text(summary_markdown(doc))
    return doc
