"""# Draping: a woven fabric formed over a hemispherical punch

A square blank of woven fabric lies on a die with a rounded circular opening and
is pressed onto it by a blank holder.  A hemispherical punch comes down through
the opening and draws the fabric in (scene ``demos/draping/hemisphere.toml``, a
quarter with symmetry edges).  The fibres are nearly inextensible and the fabric
is weak in shear, so it conforms to the dome by shearing, as a pin-jointed net
(fishnet) would: :mod:`fenics_fibershell.studies.fishnet` computes that net on the punch
independently, and the demo compares the two shear-angle fields where the FE
fabric lies on the punch.

The demo runs four cases: 0/90 and ±45 orientations, each without and with
in-plane (geodesic) fibre bending ``beta_g``; with ``--no-holder`` a fifth, 0/90
without blank holder.  What any forming run reports (the shear map on the flat
blank, the largest shear and where, the draw-in along the outline, the compressed
area: :mod:`fenics_fibershell.run.draping`) comes with every case.  The demo adds
what is special to the hemisphere: the comparison with the net, the shear angle
along the diagonal and the mid-line, the punch force against travel, the flange's
out-of-plane amplitude (wrinkles) and the largest penetration at the samples.

*Why dynamics.*  Load stepping fails at once: a flat, floppy sheet under a punch
is in the wrinkling regime from the first step (docs/contact.md).  Implicit
dynamics with a light areal mass (``rho0 = 1e-4``: shear waves cross the blank in
about 0.2 of the punch time) is close to quasi-static and regularises the tangent.

Run ``python3 demos/draping/drape.py --out results/draping`` (also under
``mpirun -n 2``; ``--quick`` for one short 0/90 run).  It writes ``draping.json``,
``summary.md`` (the table of docs/draping.md),
``drape_3d.png`` (the draped sheet coloured by shear angle, beside the net),
``profiles.png``, ``punch_force.png``, ``fishnet.png`` and, per case,
``<case>/draping.png``, ``<case>/outline.csv`` and ``<case>/fields/*.pvd`` (VTK,
Lagrange cells).
"""
import argparse
import math
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fenics_fibershell.studies import fishnet
from fenics_fibershell.run import draping, plots, postprocess
from fenics_fibershell.run.scene import from_dict, read
from fenics_fibershell.run.simulation import Simulation

comm = MPI.COMM_WORLD
HERE = Path(__file__).resolve().parent
SCENE = HERE / "hemisphere.toml"
ON_PUNCH = 5e-3          # a sample lies on the punch within this distance (punch radii)
NET_LINK = 5e-3          # link length of the pin-jointed net (punch radii): O(d^2) = 1e-5 degrees


QUICK = {"geometry.cells": [4, 4], "parameters.travel": 0.3, "dynamics.dt": 0.05}


def scene_for(case, overrides=None):
    """The demo scene for ``case`` ({"warp": degrees, "beta_g": ..., "holder": bool,
    "fillet_friction": bool, "tool_mesh": h}), with other scene keys ``overrides``
    (``{"geometry.cells": [12, 12]}``)."""
    raw = read(SCENE)
    if not case.get("holder", True):
        raw["tools"] = [t for t in raw["tools"] if t["name"] != "holder"]
    if case.get("fillet_friction"):      # the die's friction on its fillet too, as on a meshed die
        next(t for t in raw["tools"] if t["name"] == "fillet")["friction"] = "mu_f"
    if case.get("tool_mesh"):
        raw["tools"] = meshed_tools(raw, case["tool_mesh"])
    return from_dict(raw, SCENE, {"parameters.warp": case["warp"], "parameters.beta_g": case["beta_g"],
                                  **(overrides or {})})


ANALYTIC_KEYS = ("shape", "radius", "hole_radius", "minor_radius", "normal", "axis")
DIRECTIONS = {"punch": [0.0, 0.0, -1.0], "die": [0.0, 0.0, 1.0]}


def meshed_tools(raw, h):
    """The scene's punch and die (its fillet included) as gmsh triangulations of the
    analytic shapes with edges of ``h`` (meshes/hemisphere_tools.py), cut to the quarter,
    sampled at spacing ``h``; the holder stays analytic: a meshed plate's sharp hole edge is rounded by the
    sampling over 3 spacings, which moves its face near the edge by about the
    penalty's penetration (docs/contact.md)."""
    p = raw["parameters"]
    shape = {"R_p": p["R_p"], "R_d": p["R_d"], "r_f": p["r_f"], "extent": p["L"] + 0.6, "thickness": 1.0, "h": h,
             "margin": 0.5}                       # the quarter's tools: 5 spacings or more beyond x, y = 0
    meshed = [{**{k: v for k, v in t.items() if k not in ANALYTIC_KEYS}, "shape": "mesh",
               "axis": DIRECTIONS[t["name"]], "file": "gmsh:hemisphere_tools",
               "options": {"part": t["name"], **shape}, "spacing": h}
              for t in raw["tools"] if t["name"] in DIRECTIONS]
    return meshed + [t for t in raw["tools"] if t["name"] not in DIRECTIONS and t["name"] != "fillet"]


# ## The draped sheet along lines and against the net
def profile(xi, gamma, direction, band, length, bins=24):
    """Bin means of ``gamma`` against the reference distance along ``direction`` from
    the centre, over the samples within ``band`` of that line."""
    e = np.asarray(direction, float) / np.linalg.norm(direction)
    s = xi @ e
    off = np.abs(xi[:, 0] * e[1] - xi[:, 1] * e[0])
    edges = np.linspace(0.0, length, bins + 1)
    centres, means = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        keep = (off < band) & (s >= a) & (s < b)
        if keep.any():
            centres.append(0.5 * (a + b))
            means.append(float(gamma[keep].mean()))
    return centres, means


def net_shear(net, xi, warp):
    """The net's shear angle (degrees) at the material points ``xi``: node ``(i, j)``
    of the net is the point ``i d e_warp + j d e_weft`` of the flat sheet (pole at 0)."""
    from scipy.interpolate import RegularGridInterpolator
    a = math.radians(warp)
    e_warp, e_weft = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    index = np.arange(-net.n, net.n + 1) * net.d
    interpolate = RegularGridInterpolator((index, index), net.shear_angle(), bounds_error=False)
    return interpolate(np.column_stack([xi @ e_warp, xi @ e_weft]))


# ## What contact costs
def contact_cost(sim, repeat=3):
    """At the final state: seconds of one Newton iteration (assemble F and J,
    refactorise, solve; :func:`solver.newton_iteration`) and of its contact part,
    the tools' residual and Jacobian forms assembled alone (best of ``repeat``)."""
    from fenics_fibershell import compat
    from fenics_fibershell.solvers import solver
    p = sim.model.problem
    first, count = len(p.internal_forms), len(p.tools)
    forms_F, forms_J = p.residual_forms[first:first + count], p.jacobian_forms[first:first + count]
    x = compat.petsc_vector(p.state).copy()

    def clock(f):
        best = math.inf
        for _ in range(repeat):
            comm.barrier()
            start = time.perf_counter()
            f()
            best = min(best, comm.allreduce(time.perf_counter() - start, op=MPI.MAX))
        return best

    def contact():
        compat.assemble_vector_into(p.b, forms_F)
        compat.assemble_matrix_into(p.A, forms_J, p.bcs)
    lu = solver.LinearSolver(comm, "direct")
    solver.assemble_jacobian(p, x)
    lu.factor(p.A)                                   # the symbolic analysis, done once per run in SNES too
    iteration = clock(lambda: solver.newton_iteration(p, x.copy(), lu))
    contact_s = clock(contact)
    lu.close()
    return {"iteration_s": iteration, "contact_s": contact_s, "contact_share": contact_s / (iteration - contact_s)}


# ## One drape
def run_case(name, case, overrides=None, out=None, log=lambda m: None):
    """Run one case and reduce it to the demo's figures (dict) and its samples."""
    scene = scene_for(case, overrides)
    p = scene["parameters"]
    sim = Simulation(scene, comm, log=log)
    start = time.perf_counter()
    result = sim.run()
    wall = time.perf_counter() - start
    drape = draping.measure(sim.model)
    # the report's samples: a lattice inside every cell, gathered on every rank
    (pair,) = drape.map_shear                    # warp, weft
    xi, x, gamma = drape.samples["xi"], drape.samples["x"], drape.samples[f"gamma[{pair}]"]
    punch_centre = np.array([0.0, 0.0, p["R_p"] - p["start"] - p["travel"] * result["series"]["t"][-1]])
    distance = np.linalg.norm(x - punch_centre, axis=1)
    on_punch = distance < p["R_p"] * (1 + ON_PUNCH)
    net = fishnet.drape_sphere(p["R_p"], NET_LINK, 89.0, case["warp"])
    gamma_net = net_shear(net, xi, case["warp"])
    compared = on_punch & np.isfinite(gamma_net)
    difference = gamma[compared] - gamma_net[compared]
    flange = np.hypot(x[:, 0], x[:, 1]) > p["R_d"] + 1.5 * p["r_f"]     # clear of the fillet
    band, L = 0.1 * p["L"], p["L"]
    outputs, series = result["outputs"], result["series"]
    row = {
        "case": name, **case, "cells": scene["geometry"]["cells"][0], "status": result["status"],
        "message": result["message"], "dofs": result["dofs"], "steps": len(result["steps"]),
        "newton_iterations": result["newton_iterations"], "step_cuts": result["step_cuts"],
        "wall_s": wall, "timings_s": result["timings_s"],
        "shear_max_deg": drape.summary["largest_shear"]["angle_deg"], "draping": drape.summary,
        "diagonal": profile(xi, gamma, [1, 1], band, math.sqrt(2) * L),
        "mid_line": profile(xi, gamma, [1, 0], band, L),
        "net_diagonal": profile(xi[compared], gamma_net[compared], [1, 1], band, math.sqrt(2) * L),
        "draw_in_edge": -outputs["draw_in_edge"],
        "draw_in_corner": -(outputs["corner_ux"] + outputs["corner_uy"]) / math.sqrt(2),
        "travel": [p["travel"] * t for t in series["t"]], "punch_force": series["punch.force"],
        "draw_in_edge_series": [-u for u in series["draw_in_edge"]],
        "kinetic_over_strain": result["energies"]["kinetic"][-1] / result["energies"]["strain"][-1],
        "flange_amplitude": float(x[flange, 2].max() - x[flange, 2].min()) if flange.any() else 0.0,
        "fishnet": {"link": NET_LINK, "samples_on_punch": int(compared.sum()),
                    "mean_difference_deg": float(difference.mean()) if difference.size else None,
                    "max_abs_difference_deg": float(np.abs(difference).max()) if difference.size else None},
        # at the nodes (the tool report) and at the sampling points inside the cells
        "max_penetration_per_punch_radius": max(result["tools"]["punch"]["max_penetration"],
                                                float(np.max(p["R_p"] - distance, initial=0.0))) / p["R_p"],
        "tools": {k: {"force": v["force"], "area": v["area"], "max_penetration": v["max_penetration"]}
                  for k, v in result["tools"].items()},
    }
    row["cost"] = contact_cost(sim)
    if out is not None:
        drape.write(out / name, comm)
        sim.write_fields(out / name / "fields")
    r = x - punch_centre
    polar = np.degrees(np.arccos(np.clip(-r[:, 2] / np.linalg.norm(r, axis=1), -1.0, 1.0)))
    return row, {"xi": xi, "x": x, "gamma": gamma, "gamma_net": gamma_net, "on_punch": on_punch, "polar": polar}


CASES = {
    "0-90": {"warp": 0.0, "beta_g": 0.0},
    "0-90_beta_g": {"warp": 0.0, "beta_g": 1e-3},
    "pm45": {"warp": 45.0, "beta_g": 0.0},
    "pm45_beta_g": {"warp": 45.0, "beta_g": 1e-3},
}


def main():
    parser = argparse.ArgumentParser(description="woven fabric draped over a hemispherical punch")
    parser.add_argument("--out", default="results/draping")
    parser.add_argument("--cells", type=int, help="cells per side of the quarter (default: the scene's)")
    parser.add_argument("--cases", nargs="+", choices=tuple(CASES), default=list(CASES))
    parser.add_argument("--no-holder", action="store_true", help="add 0/90 without the blank holder")
    parser.add_argument("--quick", action="store_true", help="one 0/90 run on 4 x 4 cells, travel 0.3, dt 0.05")
    parser.add_argument("--tool-mesh", type=float, nargs="+", default=[], metavar="H",
                        help="add 0/90 with the tools as surface meshes of triangle edge H (docs/contact.md)")
    args = parser.parse_args()
    log = (lambda m: print(m, flush=True)) if comm.rank == 0 else (lambda m: None)
    cases = {k: CASES[k] for k in (["0-90"] if args.quick else args.cases)}
    if args.no_holder:
        cases["0-90_no_holder"] = {**CASES["0-90"], "holder": False}
    if args.tool_mesh:       # the meshed die has one friction: the analytic reference gets it on its fillet too
        cases["0-90_fillet_friction"] = {**CASES["0-90"], "fillet_friction": True}
    for h in args.tool_mesh:
        cases[f"0-90_mesh_{h:g}"] = {**CASES["0-90"], "tool_mesh": h}
    overrides = QUICK if args.quick else {"geometry.cells": [args.cells] * 2} if args.cells else {}
    rows, fields = [], {}
    with postprocess.atomic_directory(args.out, comm) as out:
        for name, case in cases.items():
            log(f"draping: case {name}")
            row, fields[name] = run_case(name, case, overrides, out, log=log)
            rows.append(row)
            f = row["fishnet"]
            log(f"  {row['status']}: {row['steps']} steps ({row['step_cuts']} cuts), "
                f"{sum(row['newton_iterations'])} Newton iterations, "
                f"{row['wall_s']:.0f} s; largest shear {row['shear_max_deg']:.1f} deg; draw-in edge "
                f"{row['draw_in_edge']:.4f}, corner {row['draw_in_corner']:.4f}; punch force "
                f"{row['punch_force'][-1]:.4f}; flange amplitude {row['flange_amplitude']:.2e}; penetration "
                f"{row['max_penetration_per_punch_radius']:.1e} R_p; against the net on the punch: mean "
                f"{number(f['mean_difference_deg'], '+.2f')}, largest {number(f['max_abs_difference_deg'], '.2f')} deg "
                f"({f['samples_on_punch']} samples); contact adds {row['cost']['contact_share']:.0%} to a Newton "
                f"iteration ({row['cost']['iteration_s'] * 1e3:.0f} ms)")
        postprocess.write_json(out / "draping.json", {"scene": str(SCENE.relative_to(HERE.parent.parent)),
                                                      "cases": rows}, comm)
        postprocess.write_atomic(out / "summary.md", summary_table(rows), comm)
        if comm.rank == 0:
            plot(rows, fields, out)
    log(f"wrote {args.out}")


def number(value, spec) -> str:
    """``value`` formatted by ``spec``, or "n/a" (a case with nothing on the punch)."""
    return "n/a" if value is None else format(value, spec)


def summary_table(rows) -> str:
    """The cases as a markdown table (docs/draping.md)."""
    header = ["case", "steps (cuts)", "Newton its per step", "wall [s]", "largest shear [deg]",
              "FE - net on the punch: mean / largest [deg]", "draw-in edge / corner", "punch force",
              "flange amplitude", "penetration / R_p", "contact / Newton iteration"]
    return postprocess.markdown_table(header, [
        [r["case"], f"{r['steps']} ({r['step_cuts']})",
         f"{min(r['newton_iterations'], default=0)}–{max(r['newton_iterations'], default=0)}", f"{r['wall_s']:.0f}",
         f"{r['shear_max_deg']:.1f}",
         f"{r['fishnet']['mean_difference_deg']:+.2f} / {r['fishnet']['max_abs_difference_deg']:.2f}",
         f"{r['draw_in_edge']:.3f} / {r['draw_in_corner']:.3f}", f"{r['punch_force'][-1]:.3f}",
         f"{r['flange_amplitude']:.1e}", f"{r['max_penetration_per_punch_radius']:.1e}",
         f"{r.get('cost', {}).get('contact_share', float('nan')):.0%}"] for r in rows])


# ## Plots
def plot(rows, fields, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors

    names = [r["case"] for r in rows]
    top = max(max(r["shear_max_deg"] for r in rows), 1.0)
    norm = colors.Normalize(0.0, top)

    # the draped sheet in 3-D, coloured by shear angle, beside the net on the punch
    first = names[0]
    f = fields[first]
    fig = plt.figure(figsize=(12, 5.5))
    plots.plot_formed_part(fig.add_subplot(1, 2, 1, projection="3d"), f["xi"], f["x"], f["gamma"], norm,
                           f"FE drape, {first}: shear angle")
    ax = fig.add_subplot(1, 2, 2)
    on = f["on_punch"] & np.isfinite(f["gamma_net"])
    ax.plot(f["gamma_net"][on], f["gamma"][on], ".", ms=3, label="samples on the punch")
    ax.plot([0, top], [0, top], "k--", lw=1, label="equal")
    ax.set_xlabel("pin-jointed net (fishnet) shear angle [deg]")
    ax.set_ylabel("FE shear angle [deg]")
    ax.set_title("the same material points on the punch")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.colorbar(cm.ScalarMappable(norm, cm.viridis), ax=fig.axes[0], shrink=0.6, label="shear angle [deg]")
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, out / "drape_3d.png")

    def two_panels(curves, xlabel, ylabels, titles, path):
        """Per case, ``curves[k](row)`` -> (x, y) in panel k."""
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for r in rows:
            for ax, curve in zip(axes, curves):
                ax.plot(*curve(r), "-o", ms=2, label=r["case"])
        if "diagonal" in titles[0]:
            axes[0].plot(*rows[0]["net_diagonal"], "k--",
                         label=f"net ({rows[0]['case']}), where the FE sheet lies on the punch")
        for ax, ylabel, title in zip(axes, ylabels, titles):
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.set_title(title)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        postprocess.save_figure_atomic(fig, out / path)

    two_panels([lambda r: r["diagonal"], lambda r: r["mid_line"]], "distance from the centre in the flat blank",
               ["shear angle [deg]"] * 2, ["along the diagonal", "along the mid-line y = 0"], "profiles.png")
    two_panels([lambda r: (r["travel"], r["punch_force"]), lambda r: (r["travel"], r["draw_in_edge_series"])],
               "punch travel", ["punch force (quarter)", "draw-in at the mid-edge"],
               ["punch force", "draw-in"], "punch_force.png")

    # FE minus net on the punch, per case
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in names:
        f = fields[name]
        on = f["on_punch"] & np.isfinite(f["gamma_net"])
        ax.plot(f["polar"][on], f["gamma"][on] - f["gamma_net"][on], ".", ms=3, label=name)
    ax.axhline(0.0, c="k", lw=0.8)
    ax.set_xlabel("polar angle on the punch [deg], from its pole")
    ax.set_ylabel("FE - net shear angle [deg]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, out / "fishnet.png")


if __name__ == "__main__":
    main()
