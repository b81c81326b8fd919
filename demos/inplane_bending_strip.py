"""# In-plane bending of a fibre-reinforced strip: what in-plane fibre bending adds

The flagship demo.  A cantilever strip whose fibres resist in-plane (geodesic)
bending, ``beta_g/2 K_g^2``, is bent in its own plane by a couple on the fibre
director at the free end (scene: ``demos/inplane_bending_strip.toml``).

* In the small-load regime the strip behaves like an Euler–Bernoulli beam whose
  bending stiffness is the membrane part plus the fibres' in-plane bending
  stiffness: ``EI = 2 mu W^3 / 12 + beta_g W`` (the neo-Hookean matrix has
  2D Young's modulus 2 mu and Poisson ratio 0).  We sweep ``beta_g`` and compare
  the tip deflection with ``M W Lx^2 / (2 EI)``.
* Then one large-moment run rolls the strip up in its plane.

Only the effects the scene names are compiled: matrix, in-plane fibre bending
and the edge couple.  Run ``python3 demos/inplane_bending_strip.py --out
results/inplane_bending_strip`` (also under ``mpirun -n 2``).
"""
import argparse
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fenics_fibershell.run import postprocess
from fenics_fibershell.run.scene import load
from fenics_fibershell.run.simulation import Simulation

comm = MPI.COMM_WORLD
HERE = Path(__file__).resolve().parent
parser = argparse.ArgumentParser(description="in-plane bending of a fibre-reinforced strip")
parser.add_argument("--out", default="results/inplane_bending_strip")
parser.add_argument("--betas", default="1e-4,1e-3,1e-2", help="beta_g values for the sweep")
args = parser.parse_args()
log = (lambda m: print(m, flush=True)) if comm.rank == 0 else (lambda m: None)

SCENE = HERE / "inplane_bending_strip.toml"


def scene_with(**parameters):
    """The demo scene with some of its ``[parameters]`` changed."""
    return load(SCENE, {f"parameters.{name}": value for name, value in parameters.items()})


# ## 1. Small moment: the beam limit, for several beta_g
mu, W, Lx, M, beta_g = (load(SCENE)["parameters"][k] for k in ("mu", "W", "Lx", "M", "beta_g"))
rows = []
for beta in [float(b) for b in args.betas.split(",")]:
    result = Simulation(scene_with(beta_g=beta), comm, log=lambda m: None).run()
    EI = 2 * mu * W ** 3 / 12 + beta * W
    beam = M * W * Lx ** 2 / (2 * EI)
    rows.append({"beta_g": beta, "tip_uy": result["outputs"]["tip_uy"], "beam": beam,
                 "newton_iterations": result["newton_iterations"], "jit_s": result["timings_s"]["jit"]})
    log(f"beta_g = {beta:8.1e}: tip u_y = {rows[-1]['tip_uy']:.6e}, beam {beam:.6e} "
        f"({rows[-1]['tip_uy'] / beam - 1:+.2%}); Newton {result['newton_iterations']}, "
        f"JIT {result['timings_s']['jit']:.1f} s")

# ## 2. A large moment: the strip rolls up in its plane
M_large = 0.3 * (2 * mu * W ** 3 / 12 + beta_g * W) / (W * Lx)      # end rotation of about 0.3 rad
sim = Simulation(scene_with(M=M_large), comm, log=log)
large = sim.run()
shape = postprocess.evaluate(sim.model.mesh, {"x": sim.model.kin.current.x})  # current positions at points

# ## Output
with postprocess.atomic_directory(args.out, comm) as out:
    postprocess.write_json(out / "strip.json", {"sweep": rows, "large_moment": {
        "M": M_large, "series": large["series"], "newton_iterations": large["newton_iterations"],
        "timings_s": large["timings_s"]}}, comm)
    sim.write_fields(out / "fields")         # the rolled-up strip: u, stretch, kappa_g, ..., tau^ab, Mbar0^ab
    gathered = comm.gather(shape[1]["x"], root=0)
    if comm.rank == 0:
        points = np.concatenate(gathered)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        b = np.array([r["beta_g"] for r in rows])
        fine = np.logspace(np.log10(b.min()) - 0.3, np.log10(b.max()) + 0.3, 60)
        axes[0].loglog(fine, M * W * Lx ** 2 / (2 * (2 * mu * W ** 3 / 12 + fine * W)), "-",
                       label="beam, EI = 2 mu W^3/12 + beta_g W")
        axes[0].loglog(b, [r["tip_uy"] for r in rows], "o", label="FE (P2, C0-IP)")
        axes[0].axhline(M * W * Lx ** 2 / (2 * (2 * mu * W ** 3 / 12)), ls=":", c="gray", label="membrane only")
        axes[0].set_xlabel(r"in-plane fibre bending stiffness $\beta_g$")
        axes[0].set_ylabel("tip deflection $u_y$")
        axes[0].set_title(f"small couple M = {M:g}")
        axes[0].legend(fontsize=8)
        axes[0].grid(alpha=0.3, which="both")
        axes[1].plot(points[:, 0], points[:, 1], ".", ms=1.5)
        axes[1].set_aspect("equal")
        axes[1].set_title(f"current shape at M = {M_large:.3g} (beta_g = 1e-3)")
        axes[1].set_xlabel("x")
        axes[1].set_ylabel("y")
        fig.tight_layout()
        postprocess.save_figure_atomic(fig, out / "strip.png")
log(f"wrote {args.out}/strip.json, strip.png and fields/*.pvd (the rolled-up strip, VTK)")
