"""# Energy drift of a large-amplitude free vibration over ten periods

The Koiter cantilever of ``demos/benchmarks/cantilever_vibration.toml``
(L x b x t = 10 x 1 x 0.1, E = 1.2e6, nu = 0, rho0 = 1, clamped at x = 0)
starts flat with the velocity of its static tip-load shape,
``v_z = v_tip (x/L)^2 (3 - x/L) / 2`` with ``v_tip = 1.5``, and swings
to a tip deflection of about 0.4 L: a geometrically nonlinear free vibration
that passes through rest in bent states, with no load and no damping
(``--start swing``).  ``--start arc`` releases it at rest from the scene's
circular arc (tip rotation 1 rad): the free end's moment is released at once,
a shock that excites every mode.  The
script integrates ten linear periods (``2 pi / omega_1 = 17.87``) at three
steps with both schemes of ``[dynamics]``:

* ``generalized_alpha`` with ``rho_inf = 1`` (the trapezoidal rule): energy
  conserving for linear problems only; on this one its energy error grows
  until Newton fails (Simo & Tarnow, ZAMP 43 (1992) 757);
* ``energy_conserving``: the midpoint rule with the averaged force
  (:class:`fenics_fibershell.solvers.dynamics.EnergyConserving`).

It reports the largest drift ``max |E(t) - E(0)| / E(0)`` of the total energy
over the run (or up to the failure), per period, and the mass ``1 . M 1``
against ``int rho0 dA = 10``.

Run ``python3 demos/dynamics/energy_drift.py --out results/energy_drift``
(also under ``mpirun -n 2``; about 20 min on 2 cores).  It writes
``energy_drift.json`` and ``energy_drift.png``.  docs/dynamics.md lists the
measured figures.
"""
import argparse
import math
from pathlib import Path

import numpy as np
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.run import postprocess
from fenics_fibershell.run.scene import load
from fenics_fibershell.run.simulation import Simulation

comm = MPI.COMM_WORLD
SCENE = Path(__file__).resolve().parents[1] / "benchmarks" / "cantilever_vibration.toml"
PERIOD = 2 * math.pi / (1.875104 ** 2 * math.sqrt(100.0 / 10.0 ** 4))   # EI = 100, rho0 b = 1, L = 10
TIP_SPEED = 1.5


SCHEMES = ("generalized_alpha", "energy_conserving")


def scene(steps_per_period, periods, scheme="generalized_alpha", start="swing"):
    """The cantilever scene started flat with the tip-load shape's velocity
    (``start = "swing"``) or at rest on the scene's circular arc (``"arc"``)."""
    swing = {"dynamics.displacement": [0.0, 0.0, 0.0],
             "dynamics.velocity": [0.0, 0.0, f"{TIP_SPEED} * (x/L)**2 * (3 - x/L) / 2"]}
    return load(SCENE, {
        "dynamics.dt": PERIOD / steps_per_period, "dynamics.t_end": periods * PERIOD, "dynamics.scheme": scheme,
        **({"dynamics.rho_inf": 1.0} if scheme == "generalized_alpha" else {}),
        "output.vtk": False, **(swing if start == "swing" else {})})


def total_mass(sim) -> float:
    """``1 . M 1`` for a unit displacement along z: the mass the matrix carries."""
    ones = compat.function(sim.model.problem.W)
    x = ufl.SpatialCoordinate(sim.model.mesh)
    one = 1.0 + x[0] - x[0]                   # a constant that keeps the mesh (UFL drops it from 1.0)
    compat.interpolate_displacement(ones, sim.model.problem, ufl.as_vector([0 * one, 0 * one, one]))
    e = compat.petsc_vector(ones)
    M = sim.mass.assemble()
    mass = e.dot(M * e)
    M.destroy()
    return mass


def per_period(t, drift, periods):
    """The largest ``|drift|`` within each period (up to the last converged step)."""
    t, drift = np.array(t), np.abs(drift)
    return [float(drift[(t >= k * PERIOD) & (t <= (k + 1) * PERIOD)].max())
            for k in range(math.ceil(periods)) if k * PERIOD <= t[-1]]


def run(scheme, steps_per_period, periods, start, log):
    sim = Simulation(scene(steps_per_period, periods, scheme, start), comm, log=lambda m: None)
    result = sim.run()
    e = result["energies"]
    drift = [(v - e["total"][0]) / e["total"][0] for v in e["total"]]
    row = {"scheme": scheme, "start": start, "steps_per_period": steps_per_period, "dt": PERIOD / steps_per_period,
           "status": result["status"], "message": result["message"], "periods_reached": e["t"][-1] / PERIOD,
           "t": e["t"], "drift": drift, "largest_drift": max(map(abs, drift)),
           "largest_drift_per_period": per_period(e["t"], drift, periods),
           "largest_tip_w": max(map(abs, result["series"]["tip_w"])), "total_mass": total_mass(sim),
           "newton_iterations": result["newton_iterations"],
           "timings_s": result["timings_s"]}
    log(f"  {scheme}, {steps_per_period} steps per period: {result['status']} after {row['periods_reached']:.2f} "
        f"periods, largest drift {row['largest_drift']:.2e} (per period: "
        f"{', '.join(f'{v:.1e}' for v in row['largest_drift_per_period'])}), largest tip deflection "
        f"{row['largest_tip_w']:.3f}, {np.mean(row['newton_iterations']):.2f} Newton its per step, "
        f"{result['timings_s']['total']:.0f} s")
    return row


def main():
    parser = argparse.ArgumentParser(description="energy drift of a nonlinear free vibration against dt")
    parser.add_argument("--out", default="results/energy_drift")
    parser.add_argument("--periods", type=float, default=10.0)
    parser.add_argument("--steps", type=int, nargs="+", default=[40, 80, 160], help="steps per linear period")
    parser.add_argument("--start", choices=("swing", "arc"), default="swing",
                        help="flat with the tip-load shape's velocity, or released at rest from the arc")
    args = parser.parse_args()
    log = (lambda m: print(m, flush=True)) if comm.rank == 0 else (lambda m: None)
    log(f"cantilever, start {args.start!r}, {args.periods:g} periods of {PERIOD:.4f}")
    runs = [run(scheme, n, args.periods, args.start, log) for scheme in SCHEMES for n in args.steps]
    log(f"  mass {runs[-1]['total_mass']:.15g} (int rho0 dA = 10)")
    with postprocess.atomic_directory(args.out, comm) as out:
        postprocess.write_json(out / "energy_drift.json", {"period": PERIOD, "periods": args.periods,
                                                           "runs": runs}, comm)
        if comm.rank == 0:
            plot(runs, out / "energy_drift.png")
    log(f"wrote {args.out}")


def plot(runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    for ax, scheme in zip(axes, SCHEMES):
        for r in (r for r in runs if r["scheme"] == scheme):
            ax.semilogy(np.array(r["t"]) / PERIOD, np.maximum(np.abs(r["drift"]), 1e-16), lw=0.8,
                        label=f"dt = T/{r['steps_per_period']}" + ("" if r["status"] == "ok" else " (failed)"))
        ax.set_title(f"{scheme.replace('_', ' ')}, start {runs[0]['start']}")
        ax.set_xlabel("t / T (linear period)")
        ax.set_ylabel("|E(t) - E(0)| / E(0)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    conv = axes[2]
    for scheme, style in zip(SCHEMES, ("o-", "s-")):
        rows = [r for r in runs if r["scheme"] == scheme]
        conv.loglog([r["dt"] for r in rows], [r["largest_drift"] for r in rows], style, label=scheme)
    conv.set_xlabel("dt")
    conv.set_ylabel("largest |E - E(0)| / E(0) over the run")
    conv.legend(fontsize=7)
    conv.grid(alpha=0.3, which="both")
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, path)
    plt.close(fig)


if __name__ == "__main__":
    main()
