"""# Draping: a woven fabric formed over the double dome

The double dome is the composites community's forming benchmark (the
woven-composites benchmark exercise): a punch of two domes joined by a saddle
forms a square blank through a die whose opening follows it, while a blank holder
presses the flange.  Its published drawing was not reachable here, so the
proportions are ours (``meshes/double_dome_tools.py``; docs/draping.md, "The double
dome").  The tools are gmsh surfaces, sampled into a smooth signed distance
(docs/contact.md): nothing here is an analytic shape.

The scene is ``demos/draping/double_dome.toml`` (a quarter with symmetry edges; the
fabric and the process of the hemisphere drape).  The demo forms it with the 0/90
and the +-45 layups, each on three meshes of the blank, and reports per run what
any forming run reports (:mod:`fenics_fibershell.run.draping`: the shear map, the
largest shear and where, the draw-in, the compressed area) and the punch force;
then each figure against the mesh.

Run ``python3 demos/draping/double_dome.py --out results/double_dome`` (also under
``mpirun -n 2``; ``--quick`` for one coarse 0/90 run with short travel).  It writes
``double_dome.json``, ``convergence.md`` (the table of docs/draping.md),
``double_dome_3d.png`` (the formed part coloured by shear angle), ``punch_force.png``,
``convergence.png`` and, per run, ``<case>/draping.png``, ``<case>/outline.csv`` and
``<case>/fields/*.pvd`` (VTK, Lagrange cells).
"""
import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fenics_fibershell.run import draping, plots, postprocess
from fenics_fibershell.run.scene import from_dict, read
from fenics_fibershell.run.simulation import Simulation

comm = MPI.COMM_WORLD
HERE = Path(__file__).resolve().parent
SCENE = HERE / "double_dome.toml"
LAYUPS = {"0-90": 0.0, "pm45": 45.0}          # the warp's angle from the domes' axis x
MESHES = (6, 12, 18)                          # cells per side of the quarter blank
# the part: the whole travel, and tools fine enough for it (docs/draping.md: at 0.025 they
# err by 7.4e-5 where the fillets end, less than the 2e-4 the holder presses the sheet in
# at a penalty of 1e4); the scene as written is the coarse variant (--quick)
TOOL_H, PENALTY = 0.025, 1e4
FORMING = {"parameters.travel": 0.9, "dynamics.dt": 0.0125}


def scene_for(warp, cells, tool_h, penalty, overrides=None):
    """The demo scene with the warp at ``warp`` degrees, ``cells`` x ``cells`` cells,
    the tools triangulated and sampled at ``tool_h`` with contact ``penalty``, other
    keys ``overrides``."""
    raw = read(SCENE)
    for tool in raw["tools"]:
        tool["options"] = {**tool["options"], "h": tool_h}
        tool["spacing"] = tool_h
        tool["penalty"] = penalty
    return from_dict(raw, SCENE, {"parameters.warp": warp, "geometry.cells": [cells, cells], **(overrides or {})})


# ## One forming run
def run_case(name, layup, cells, tool_h, penalty, overrides=None, out=None, log=lambda m: None):
    """Run one layup on one mesh; its figures (dict) and its samples for the 3-D plot."""
    warp = LAYUPS[layup]
    scene = scene_for(warp, cells, tool_h, penalty, overrides)
    p = scene["parameters"]
    sim = Simulation(scene, comm, log=log)
    start = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - start
    drape = draping.measure(sim.model)
    (pair,) = drape.map_shear
    tools, series = result["tools"], result["series"]
    vertical = {k: v["force"][2] for k, v in tools.items()}
    row = {
        "case": name, "layup": layup, "warp": warp, "cells": cells, "tool_h": tool_h, "penalty": penalty,
        "status": result["status"],
        "message": result["message"], "warnings": result["warnings"], "dofs": result["dofs"],
        "steps": len(result["steps"]), "newton_iterations": result["newton_iterations"],
        "step_cuts": result["step_cuts"], "wall_s": wall, "timings_s": result["timings_s"],
        "largest_shear": drape.summary["largest_shear"], "draping": drape.summary,
        "draw_in_x": -result["outputs"]["draw_in_x"], "draw_in_y": -result["outputs"]["draw_in_y"],
        "travel": [p["travel"] * t for t in series["t"]], "punch_force": series["punch.force"],
        # quasi-static check: the die carries the punch and the holder (z up; the sheet is massless at rest)
        "force_imbalance": abs(vertical["die"] + vertical["punch"] + vertical["holder"]) / abs(vertical["die"]),
        "compressed_area_fraction": drape.summary["wrinkling"]["compressed_area_fraction"],
        "tools": {k: {"force": v["force"], "area": v["area"], "max_penetration": v["max_penetration"],
                      "max_penetration_per_cell_size": v["max_penetration_per_cell_size"]} for k, v in tools.items()},
        "cost": {"tool_sampling_s": {k: v["surface"]["sampling_s"] for k, v in tools.items()}},
    }
    if out is not None:
        drape.write(out / name, comm)
        sim.write_fields(out / name / "fields")
    samples = {"xi": drape.samples["xi"], "x": drape.samples["x"], "gamma": drape.samples[f"gamma[{pair}]"]}
    return row, samples


def main():
    parser = argparse.ArgumentParser(description="woven fabric formed over the double dome")
    parser.add_argument("--out", default="results/double_dome")
    parser.add_argument("--layups", nargs="+", choices=tuple(LAYUPS), default=list(LAYUPS))
    parser.add_argument("--meshes", type=int, nargs="+", default=list(MESHES), metavar="N",
                        help="cells per side of the quarter blank")
    parser.add_argument("--tool-h", type=float, default=TOOL_H, help="the tools' triangle edge and grid spacing")
    parser.add_argument("--penalty", type=float, default=PENALTY,
                        help="the tools' contact penalty (coarser tools need a softer one: docs/draping.md)")
    parser.add_argument("--quick", action="store_true",
                        help="the scene as written: 0/90, 6 x 6 cells, tools at 0.05 (penalty 3e3), travel 0.3")
    args = parser.parse_args()
    log = (lambda m: print(m, flush=True)) if comm.rank == 0 else (lambda m: None)
    if args.quick:                # the scene as written
        raw = read(SCENE)
        runs = [("0-90", raw["geometry"]["cells"][0], raw["tools"][0]["spacing"])]
        penalty, overrides = raw["tools"][0]["penalty"], {}
    else:
        runs = [(layup, n, args.tool_h) for layup in args.layups for n in args.meshes]
        penalty, overrides = args.penalty, FORMING
    rows, samples = [], {}
    with postprocess.atomic_directory(args.out, comm) as out:
        for layup, cells, tool_h in runs:
            name = f"{layup}_{cells}"
            log(f"double dome: {name} ({cells} x {cells} cells, tools at {tool_h:g})")
            row, samples[name] = run_case(name, layup, cells, tool_h, penalty, overrides, out, log=log)
            rows.append(row)
            s = row["largest_shear"]
            log(f"  {row['status']}: {row['steps']} steps ({row['step_cuts']} cuts), "
                f"{sum(row['newton_iterations'])} Newton iterations, {row['wall_s']:.0f} s; largest shear "
                f"{s['angle_deg']:.2f} deg at {np.round(s['flat'], 3).tolist()} of the flat blank; draw-in "
                f"x {row['draw_in_x']:.4f}, y {row['draw_in_y']:.4f}; punch force {row['punch_force'][-1]:.4f}; "
                f"compressed {row['compressed_area_fraction']:.1%}; force imbalance {row['force_imbalance']:.1e}")
        postprocess.write_json(out / "double_dome.json", {"scene": str(SCENE.relative_to(HERE.parent.parent)),
                                                          "runs": rows}, comm)
        postprocess.write_atomic(out / "convergence.md", convergence_table(rows), comm)
        if comm.rank == 0:
            plot(rows, samples, out)
    log(f"wrote {args.out}")


def convergence_table(rows) -> str:
    """The runs as a markdown table, each layup's meshes in a row each (docs/draping.md)."""
    header = ["layup", "cells", "dofs", "steps (cuts)", "Newton its", "wall [s]", "largest shear [deg]",
              "at (flat blank)", "draw-in x / y", "punch force", "compressed area", "force imbalance"]
    return postprocess.markdown_table(header, [
        [r["layup"], str(r["cells"]), str(r["dofs"]), f"{r['steps']} ({r['step_cuts']})",
         str(sum(r["newton_iterations"])), f"{r['wall_s']:.0f}", f"{r['largest_shear']['angle_deg']:.2f}",
         "({:.2f}, {:.2f})".format(*r["largest_shear"]["flat"]), f"{r['draw_in_x']:.4f} / {r['draw_in_y']:.4f}",
         f"{r['punch_force'][-1]:.4f}", f"{r['compressed_area_fraction']:.1%}", f"{r['force_imbalance']:.1e}"]
        for r in rows])


# ## Plots
def plot(rows, samples, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors

    # the formed part of each layup on its finest mesh, coloured by shear angle
    finest = {r["layup"]: r for r in rows}               # rows run coarse to fine per layup
    top = max(max(abs(r["largest_shear"]["angle_deg"]) for r in finest.values()), 1.0)
    norm = colors.Normalize(-top, top)
    fig = plt.figure(figsize=(6.5 * len(finest), 5.5))
    for k, (layup, r) in enumerate(finest.items()):
        f = samples[r["case"]]
        plots.plot_formed_part(fig.add_subplot(1, len(finest), k + 1, projection="3d"), f["xi"], f["x"], f["gamma"],
                               norm, f"{layup}, {r['cells']} x {r['cells']} cells (quarter): shear angle")
    fig.colorbar(cm.ScalarMappable(norm, cm.viridis), ax=fig.axes, shrink=0.6, label="shear angle [deg]")
    postprocess.save_figure_atomic(fig, out / "double_dome_3d.png")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in rows:
        ax.plot(r["travel"], r["punch_force"], "-", label=f"{r['layup']}, {r['cells']} cells")
    ax.set_xlabel("punch travel [dome radii]")
    ax.set_ylabel("punch force (quarter)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, out / "punch_force.png")
    plt.close(fig)

    # each figure against the cell size of the blank
    figures = [("largest shear [deg]", lambda r: abs(r["largest_shear"]["angle_deg"])),
               ("draw-in at (L, 0)", lambda r: r["draw_in_x"]), ("draw-in at (0, L)", lambda r: r["draw_in_y"]),
               ("punch force", lambda r: r["punch_force"][-1])]
    fig, axes = plt.subplots(1, len(figures), figsize=(4 * len(figures), 3.6))
    for ax, (label, value) in zip(axes, figures):
        for layup in finest:
            mine = [r for r in rows if r["layup"] == layup]
            ax.plot([r["cells"] for r in mine], [value(r) for r in mine], "o-", label=layup)
        ax.set_xscale("log")
        ax.set_xlabel("cells per side of the quarter")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, out / "convergence.png")
    plt.close(fig)


if __name__ == "__main__":
    main()
