"""# The fabric limit: how the inextensibility constraint is discretised

Inextensible fibres (``Lambda_i = 1``, e:constrainedW) are imposed by Lagrange
multipliers ``q_i`` mixed with the P2 displacement.  This study measures, for
the options of the ``inextensible`` term (docs/scenes.md),

1. **inf-sup stability**: the smallest generalized singular value ``beta_h`` of
   the linearised constraint (H1 norm of ``u``, L2 norm of ``q``) against ``h``,
   and the spurious multiplier modes (forces that do no work), on the
   bias-extension meshes (crossed cells) and the picture frame;
2. **what it does to the bias extension** without in-plane bending: the central
   zone against the pin-jointed net, and how inextensible the fibres stay
   (largest and mean ``|Lambda - 1|`` per zone), for the augmentation ``r`` of
   the proximal augmented Lagrangian, on fibre-aligned (crossed) and
   non-aligned (right-diagonal) cells.

Run ``python3 demos/bias_extension/constraint_study.py --out results/constraint_study``
(about 4 minutes; ``--quick`` for the coarsest meshes; also under ``mpirun -n 2``).  It writes ``constraint_study.json``,
``inf_sup.png`` and ``augmentation.png``; docs/hard-cases.md shows the figures.
"""
import argparse
import importlib.util
from pathlib import Path

from mpi4py import MPI

from fenics_fibershell.run import postprocess
from fenics_fibershell.solvers import stability
from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import load
from fenics_fibershell.run.simulation import Simulation

comm = MPI.COMM_WORLD
HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("bias_study", HERE / "study.py")
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)

SPACES = ("P(k-1)", "DG0", "P(k)", "DG1")
AUGMENTATIONS = (0.0, 1.0, 100.0, 1e4)        # r; eps_a = 1e-2, so r / eps_a = 0, 1e2, 1e4, 1e6


# ## 1. Inf-sup constant and spurious modes at the reference state
def inf_sup(scene):
    sim = Simulation(scene, comm, log=lambda m: None)
    sim.model.problem.compile()
    row = stability.inf_sup(sim.model.problem, comm).as_dict()
    row.pop("seconds")                          # run-dependent: the JSON is compared across rank counts
    return row


def bias_inf_sup(cells, space):
    """The bias extension without in-plane bending, plain multipliers of ``space``."""
    scene = study.scene_with(cells=cells, beta_g=0.0, constraint={"multiplier": space, "augmentation": 0.0})
    return {"case": "bias extension", "cells": [cells, 2 * cells], "h": 1.0 / cells, "space": space,
            **inf_sup(scene)}


def picture_frame_inf_sup(cells, space):
    """The picture frame (every edge prescribed) with inextensible fibres."""
    scene = load(verify.BENCHMARKS / "picture_frame.toml", {
        "geometry.cells": [cells, cells],
        "energy[1]": {"term": "inextensible", "fibres": ["warp", "weft"], "multiplier": space, "augmentation": 0.0}})
    return {"case": "picture frame", "cells": [cells, cells], "h": 1.0 / cells, "space": space, **inf_sup(scene)}


# ## 2. The bias extension against the augmentation
def bias_run(cells, r, diagonal):
    row, _ = study.run_case(cells, 0.0, constraint={"augmentation": r}, diagonal=diagonal)
    net = study.pin_jointed_shear(0.28)
    z = {k: abs(v) for k, v in row["zones"].items()}
    return {"cells": [cells, 2 * cells], "diagonal": diagonal, "augmentation": r, "status": row["status"],
            "zone_A": z["A"], "zone_A_error": z["A"] / net - 1, "B_over_A": z["B"] / z["A"], "zone_C": z["C"],
            "force": row["force"][-1], "stretch": row["stretch"], "newton_iterations": row["newton_iterations"]}


def main():
    parser = argparse.ArgumentParser(description="inextensibility constraint: inf-sup and the bias extension")
    parser.add_argument("--out", default="results/constraint_study")
    parser.add_argument("--quick", action="store_true", help="the coarsest meshes and two augmentations only")
    args = parser.parse_args()
    log = (lambda m: print(m, flush=True)) if comm.rank == 0 else (lambda m: None)
    rows = []
    for cells in (4,) if args.quick else (4, 8, 12):
        for space in SPACES if cells == 4 else SPACES[:2]:       # the richer ones: spurious modes from 4 x 8 on
            rows.append(bias_inf_sup(cells, space))
            log(f"inf-sup, bias extension {cells} x {2 * cells}, {space}: beta_h = {rows[-1]['beta']:.4f}, "
                f"{rows[-1]['spurious']} spurious of {rows[-1]['multiplier_dofs']}")
    for cells in (3,) if args.quick else (3, 6):
        for space in SPACES[:2]:
            rows.append(picture_frame_inf_sup(cells, space))
            log(f"inf-sup, picture frame {cells} x {cells}, {space}: {rows[-1]['spurious']} spurious modes")
    runs = []
    for diagonal in ("crossed",) if args.quick else ("crossed", "right"):
        for r in AUGMENTATIONS[::2] if args.quick else AUGMENTATIONS:
            runs.append(bias_run(4 if args.quick else 8, r, diagonal))
            x = runs[-1]
            log(f"bias extension {runs[-1]['cells']} {diagonal}, r = {r:g}: zone A {x['zone_A']:.3f} deg "
                f"({100 * x['zone_A_error']:+.2f}% against the net), force {x['force']:.5f}, "
                f"max |Lambda - 1| {max(s['max'] for s in x['stretch'].values()):.1e}")
    with postprocess.atomic_directory(args.out, comm) as out:
        postprocess.write_json(out / "constraint_study.json", {"inf_sup": rows, "bias": runs}, comm)
        if comm.rank == 0:
            plot(rows, runs, out)
    log(f"wrote {args.out}")


def plot(rows, runs, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 4))
    for space in SPACES[:2]:
        mine = [r for r in rows if r["case"] == "bias extension" and r["space"] == space]
        ax.loglog([r["h"] for r in mine], [r["beta"] for r in mine], "o-", label=space)
    h = [1 / 4, 1 / 12]
    ax.loglog(h, [0.28 * v * 4 for v in h], "k:", label="slope 1")
    ax.set_xlabel("h (bias extension, crossed cells)")
    ax.set_ylabel("inf-sup constant beta_h")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "inf_sup.png", dpi=120)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    for diagonal, style in (("crossed", "o-"), ("right", "s--")):
        mine = [r for r in runs if r["diagonal"] == diagonal and r["augmentation"] > 0]
        r = [x["augmentation"] / 1e-2 for x in mine]
        axes[0].loglog(r, [abs(x["zone_A_error"]) for x in mine], style, label=diagonal)
        axes[1].loglog(r, [x["force"] for x in mine], style, label=diagonal)
    axes[0].set_ylabel("|zone A / net - 1|")
    axes[1].set_ylabel("force on the moving clamp")
    for ax in axes:
        ax.set_xlabel("r / eps_a")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "augmentation.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
