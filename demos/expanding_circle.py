"""# Circle fibres in an expanding plane: which geodesic curvature is right?

A flat annulus ``1 <= |X| <= 2`` carries one family of concentric circular
fibres, ``L ~ (-Y, X)``.  It is expanded homogeneously, ``F = lam I``, and we
follow the geodesic curvature of the fibres (theory, Sec. s:criticalexample):

* the exact value is ``kappa_g = 1/r = 1/(lam R)``;
* in this Cartesian parametrisation every Christoffel symbol vanishes, so the
  Christoffel part ``kappa_g^Gamma`` -- the whole of the straight-fibre formula
  (e:kg2) -- is 0 and the director-gradient part ``kappa_g^L`` (e:kgok) carries
  all of it;
* the stretch-excluded change ``k_g = kappa_g lam - kappa_g^0`` vanishes (the
  fibres are stretched, not bent), while the absolute and nominal changes do not.

The displacement is a P2 field on a gmsh mesh of the parameter domain
(``meshes/annulus.py``); quantities are surface averages weighted by ``R``.

Run: ``python3 demos/expanding_circle.py --out results/expanding_circle``
(also under ``mpirun -n 2``).  Writes ``measures.json``, ``measures.png`` and
``fields/`` (VTK, Lagrange cells) in the output directory.
"""
import argparse
import time

import numpy as np
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.discretisation import geometry
from fenics_fibershell.run import postprocess
from fenics_fibershell.theory.kinematics import Kinematics

comm = MPI.COMM_WORLD
parser = argparse.ArgumentParser(description=__doc__.splitlines()[0].lstrip("# "))
parser.add_argument("--out", default="results/expanding_circle", help="output directory")
parser.add_argument("--h", type=float, default=0.15, help="mesh size")
parser.add_argument("--steps", type=int, default=6, help="number of stretch values in [1, 2]")
args = parser.parse_args()


def log(message):
    if comm.rank == 0:
        print(message, flush=True)


# ## Mesh, reference map and fibres
start = time.perf_counter()
mesh, _, _, _ = geometry.from_gmsh_script("annulus", comm, inner_radius=1.0, outer_radius=2.0, h=args.h)
xi = ufl.SpatialCoordinate(mesh)
X = geometry.plane(xi)                          # Cartesian parametrisation
V = compat.vector_space(mesh, 2)
u = compat.function(V, "displacement")
kin = Kinematics(X, u, [ufl.as_vector((-xi[1], xi[0]))])
fibre = kin.fibres[0]

# ## The measures, as R-weighted surface averages
# R kappa_g = 1/lam exactly, so every average below has a closed form.
R = ufl.sqrt(xi[0] ** 2 + xi[1] ** 2)
measures = {
    "R kappa_g": R * fibre.kappa_g,
    "R kappa_g^Gamma (e:kg2)": R * fibre.kappa_g_Gamma,
    "R kappa_g^L": R * fibre.kappa_g_L,
    "R k_g absolute": R * fibre.curvature_change("geodesic", "absolute"),
    "R k_g stretch-excluded": R * fibre.curvature_change("geodesic", "stretch_excluded"),
    "R K_g nominal": R * fibre.curvature_change("geodesic", "nominal"),
}
exact = {
    "R kappa_g": lambda lam: 1 / lam,
    "R kappa_g^Gamma (e:kg2)": lambda lam: 0.0,
    "R kappa_g^L": lambda lam: 1 / lam,
    "R k_g absolute": lambda lam: 1 / lam - 1,
    "R k_g stretch-excluded": lambda lam: 0.0,
    "R K_g nominal": lambda lam: lam - 1,
}
area = postprocess.integral(ufl.as_ufl(1.0), mesh)
dofs = V.dofmap.index_map.size_global * V.dofmap.index_map_bs
log(f"annulus 1 <= R <= 2, h = {args.h}: {dofs} displacement dofs on {comm.size} rank(s)")

stretches = np.linspace(1.0, 2.0, args.steps)
rows = []
header = f"{'lam':>5} " + " ".join(f"{name:>24}" for name in measures)
log(header)
for lam in stretches:
    u.interpolate(lambda x, lam=lam: np.vstack([(lam - 1) * x[0], (lam - 1) * x[1], 0 * x[0]]))
    values = {name: postprocess.integral(e, mesh) / area for name, e in measures.items()}
    rows.append({"lambda": float(lam), **values})
    log(f"{lam:5.2f} " + " ".join(f"{v:24.12f}" for v in values.values()))

errors = {name: max(abs(row[name] - exact[name](row["lambda"])) for row in rows) for name in measures}
log("max |average - closed form| over the stretches: " +
    ", ".join(f"{name}: {err:.1e}" for name, err in errors.items()))

# ## Output: JSON, a plot and the fields of the last state
with postprocess.atomic_directory(args.out, comm) as out:
    postprocess.write_json(out / "measures.json", {
        "case": "circle fibres in an expanding plane, Cartesian parametrisation",
        "mesh_size": args.h, "dofs": int(dofs), "ranks": comm.size,
        "rows": rows, "max_error_vs_closed_form": errors,
        "versions": compat.library_versions(), "wall_time_s": time.perf_counter() - start,
    }, comm)
    if comm.rank == 0:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        fine = np.linspace(1.0, 2.0, 101)
        panels = {axes[0]: list(exact)[:3], axes[1]: list(exact)[3:]}
        for ax, names in panels.items():
            for name, marker, size in zip(names, "osd", (10, 7, 4)):
                line, = ax.plot(fine, [exact[name](s) for s in fine], lw=1)
                ax.plot(stretches, [row[name] for row in rows], marker, ms=size, mfc="none",
                        color=line.get_color(), label=name)
            ax.set_xlabel(r"stretch $\lambda$")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        axes[0].set_title("geodesic curvature and its parts")
        axes[1].set_title("curvature-change measures")
        axes[0].set_ylabel(r"$R\times$ measure  (markers: FE, lines: closed form)")
        postprocess.save_figure_atomic(fig, out / "measures.png")
    S = compat.scalar_space(mesh, 2)
    fields = []
    for name, expr in {"kappa_g": fibre.kappa_g, "kappa_g_Gamma": fibre.kappa_g_Gamma,
                       "kappa_g_L": fibre.kappa_g_L, "fibre_stretch": fibre.lam}.items():
        field = compat.function(S, name)
        compat.interpolate_expression(field, expr)
        fields.append(field)
    compat.write_vtk(out / "fields" / "curvatures.pvd", mesh, fields)
    compat.write_vtk(out / "fields" / "displacement.pvd", mesh, [u])
log(f"wrote {args.out}/measures.json, measures.png, fields/*.pvd")
