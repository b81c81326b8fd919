"""What a forming run reports about a fabric sheet: the shear between its fibre
families, where it is largest, the blank's outline and draw-in, and where the
membrane is in compression (wrinkling).

``fibershell run`` (:func:`simulation.run_scene`) measures this for every scene with
two or more fibre families (:func:`measure`) and writes it (:meth:`Drape.write`): ``result.json["draping"]``,
``draping.png`` (the shear map on the flat blank, the outline before and after, the
draw-in along it) and ``outline.csv``.  :func:`fields` adds the matching VTK fields.

Conventions: the shear angle of families ``a, b`` is the change of the angle
between them (:meth:`Kinematics.shear_angle`), in degrees, positive when they
close.  The draw-in at a point of the outline is ``-(x - X) . N``: the
displacement against ``N``, the reference outline's outward unit conormal (in the
reference tangent plane, normal to the outline); positive where the edge is drawn
in.  Lengths are the scene's.  The membrane stress is the mixed tensor
``tau^a_b = tau^ac a_cb`` (e:consticomoo; per reference area, force per length):
its smaller principal value below ``-COMPRESSION_TOLERANCE`` times the largest
principal magnitude marks compression, where a sheet without bending stiffness
would wrinkle.
"""
from __future__ import annotations

import csv
import io
import itertools
import math
from dataclasses import dataclass

import numpy as np
import ufl

from fenics_fibershell import compat
from fenics_fibershell.run import postprocess

COMPRESSION_TOLERANCE = 1e-3

# The reference triangle: its vertices V0 V1 V2 and the midpoints M0 M1 M2 of its
# facets (facet f lies opposite V_f, as in basix and DOLFINx), the centroid, and a
# lattice inside it for the statistics.
V0, V1, V2, M0, M1, M2, CENTROID = range(7)
NODES = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.0, 0.5], [0.5, 0.0], [1 / 3, 1 / 3]])
SUBTRIANGLES = np.array([[V0, M2, M1], [M2, V1, M0], [M1, M0, V2], [M2, M0, M1]])
FACETS = np.array([[V1, M0, V2], [V0, M1, V2], [V0, M2, V1]])      # start, middle, end
FACET_TANGENTS = np.array([[-1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])      # start to end, reference coordinates
SIMPSON = np.array([1.0, 4.0, 1.0]) / 6.0                               # a facet's start, middle, end
LATTICE = postprocess.triangle_lattice(6)
POINTS = np.vstack([NODES, LATTICE])


def applies(model) -> bool:
    """Whether :func:`measure` reports on ``model``: two or more fibre families on
    triangle cells (its sample points are the triangle's)."""
    return len(model.family_index) >= 2 and model.mesh.ufl_cell().cellname() == "triangle"


def pairs(model) -> list:
    """``(name_a, name_b, k_a, k_b)`` for every pair of fibre families."""
    return [(a, b, model.family_index[a], model.family_index[b])
            for a, b in itertools.combinations(model.family_index, 2)]


def shear_angles_deg(model) -> dict:
    """``{"a,b": UFL shear angle in degrees}`` for every pair of families."""
    return {f"{a},{b}": model.kin.shear_angle(i, j) * 180 / math.pi for a, b, i, j in pairs(model)}


def principal_membrane_stresses(model):
    """Smaller and larger eigenvalue of ``tau^a_b = tau^ac a_cb`` (UFL)."""
    p, kin = model.problem, model.kin
    tau, a = sum(e.tau for e in p.effects), kin.current.a_ab
    half_trace = ufl.inner(tau, a) / 2                       # tau^ab a_ab / 2
    root = ufl.sqrt(ufl.max_value(half_trace ** 2 - ufl.det(tau) * ufl.det(a), 0.0))
    return half_trace - root, half_trace + root


def fields(model) -> tuple[dict, dict]:
    """``(vector, scalar)`` UFL fields for VTK: per family ``fibre_direction[a]``
    (the unit tangent ``l`` in the current configuration, e:belldef); with two or
    more families ``shear_angle_deg[a,b]`` per pair and the smaller principal
    membrane stress ``membrane_stress_min`` (< 0: compressed)."""
    kin = model.kin
    vectors = {f"fibre_direction[{name}]": kin.fibres[k].l for name, k in model.family_index.items()}
    scalars = {f"shear_angle_deg[{label}]": g for label, g in shear_angles_deg(model).items()}
    if scalars:
        scalars["membrane_stress_min"] = principal_membrane_stresses(model)[0]
    return vectors, scalars


@dataclass
class Drape:
    """The measured drape (every rank holds all of it)."""
    summary: dict          # for result.json
    outline: list          # per closed loop of the outline, a dict of arrays (s, X, x, draw_in, edge)
    map_xi: np.ndarray     # (cells, 6, 2) the cells' P2 nodes in the flat blank (parameter plane)
    map_shear: dict        # pair label -> (cells, 6) shear angle [deg] at those nodes
    samples: dict          # the lattice inside every cell: xi, X, x, smaller, larger, area, gamma[label] [deg]

    def write(self, directory, comm) -> None:
        """``outline.csv`` and ``draping.png`` into ``directory`` (rank 0)."""
        if comm.rank != 0:
            return
        postprocess.write_atomic(directory / "outline.csv", outline_csv(self.outline))
        plot(self, directory / "draping.png")


def measure(model) -> Drape:
    """The drape of ``model``'s current state (collective; a scene with two or more families)."""
    kin, comm = model.kin, model.mesh.comm
    gamma = shear_angles_deg(model)
    smaller, larger = principal_membrane_stresses(model)
    xi, v = postprocess.evaluate(model.mesh, {
        "X": kin.reference.x, "x": kin.current.x, "N": kin.reference.n, "smaller": smaller, "larger": larger,
        # d X / d(reference-cell coordinates): the tangent of a facet at each of its points
        "dX": kin.reference.a_cov * ufl.Jacobian(model.mesh),
        # reference area per unit area of the reference triangle
        "area": abs(ufl.JacobianDeterminant(model.mesh)) * kin.reference.area_ratio,
        **{f"gamma[{k}]": g for k, g in gamma.items()}}, points=POINTS)
    per_cell = {k: a.reshape((-1, len(POINTS)) + a.shape[1:]) for k, a in {"xi": xi, **v}.items()}
    outline = _outline(model, per_cell)
    lattice = {k: postprocess.gather(comm, a[:, len(NODES):].reshape((-1,) + a.shape[2:]))
               for k, a in per_cell.items() if k not in ("N", "dX")}       # those serve the outline only
    summary = {"families": list(model.family_index), "shear_deg": {}, "largest_shear": None}
    for label in gamma:
        g = lattice[f"gamma[{label}]"]
        k = _first_largest(np.abs(g), lattice["xi"])
        summary["shear_deg"][label] = {"largest": float(g[k]), "min": float(g.min()), "max": float(g.max()),
                                       **_where(lattice, k)}
        if summary["largest_shear"] is None or abs(g[k]) > abs(summary["largest_shear"]["angle_deg"]):
            summary["largest_shear"] = {"pair": label, "angle_deg": float(g[k]), **_where(lattice, k)}
    summary["draw_in"] = _draw_in_summary(outline)
    summary["wrinkling"] = _wrinkling(lattice)
    nodes = {k: postprocess.gather(comm, a[:, :CENTROID]) for k, a in per_cell.items()
             if k == "xi" or k.startswith("gamma")}
    return Drape(summary, outline, nodes["xi"], {k: nodes[f"gamma[{k}]"] for k in gamma}, lattice)


def headline(summary) -> str:
    """One line of :attr:`Drape.summary` for the run's log."""
    shear, draw_in, wrinkling = summary["largest_shear"], summary["draw_in"], summary["wrinkling"]
    line = (f"drape: largest shear {shear['angle_deg']:.2f} deg [{shear['pair']}] at "
            f"({', '.join(f'{v:.4g}' for v in shear['flat'])}) of the flat blank")
    if draw_in:
        line += f"; draw-in up to {draw_in['max']:.4g}"
    return line + f"; {wrinkling['compressed_area_fraction']:.1%} of the sheet in compression"


def _first_largest(values, xi) -> int:
    """The index of the largest of ``values``: of those within 1e-6 of it (a symmetric
    sheet has its largest value twice, equal to round-off), the one first in the flat
    blank's (xi_1, xi_2) order, so that any rank count reports the same place."""
    values = np.where(np.isnan(values), -np.inf, values)      # a NaN is never the largest
    top = values.max()
    near = np.flatnonzero(values >= top - 1e-6 * max(abs(top), 1e-300))
    return int(near[np.lexsort((xi[near, 1], xi[near, 0]))[0]])


def _where(samples, k) -> dict:
    """Location of sample ``k``: flat blank, reference and current point."""
    return {"flat": samples["xi"][k].tolist(), "reference": samples["X"][k].tolist(), "current": samples["x"][k].tolist()}


def _wrinkling(lattice) -> dict:
    smaller, larger, area = lattice["smaller"], lattice["larger"], lattice["area"]
    scale = float(max(np.abs(smaller).max(), np.abs(larger).max()))
    compressed = smaller < -COMPRESSION_TOLERANCE * scale
    k = _first_largest(-smaller, lattice["xi"])
    return {"indicator": "smaller principal membrane stress tau^a_b below -1e-3 of the largest principal magnitude",
            "compressed_area_fraction": float(area[compressed].sum() / area.sum()),
            "min_membrane_stress": float(smaller[k]), "largest_principal_magnitude": scale, **_where(lattice, k)}


# -- the outline ----------------------------------------------------------------------
def _outline(model, per_cell) -> list:
    """The boundary facets (start, middle, end points) of the owned cells, gathered and
    chained into closed loops of the reference outline."""
    comm, p = model.mesh.comm, model.problem
    cells, local, facets = compat.owned_boundary_facets(model.mesh)
    names = {edge.tag: name for name, edge in p.edges.items()}
    tag_of = dict(zip(p.facet_tags.indices.tolist(), p.facet_tags.values.tolist()))
    take = FACETS[local]                                          # (facets, 3) point numbers
    segment = {k: per_cell[k][cells[:, None], take] for k in ("xi", "X", "x", "N", "dX")}
    inward = per_cell["X"][cells, CENTROID][:, None, :] - segment["X"]
    tangent = np.einsum("fpia,fa->fpi", segment["dX"], FACET_TANGENTS[local])   # exact on curved edges
    conormal = np.cross(tangent, segment["N"])
    conormal /= np.linalg.norm(conormal, axis=2)[..., None]
    conormal *= np.where(np.einsum("fpi,fpi->fp", conormal, inward) > 0, -1.0, 1.0)[..., None]
    draw_in = 0.0 - np.einsum("fpi,fpi->fp", segment["x"] - segment["X"], conormal)   # no -0.0
    edge = [names.get(tag_of.get(int(f)), "") for f in facets]
    gathered = [comm.allgather(a) for a in (segment["xi"], segment["X"], segment["x"], draw_in, edge)]
    xi, X, x, d = (np.concatenate(parts) for parts in gathered[:4])
    return _chain(xi, X, x, d, [e for part in gathered[4] for e in part])


def _chain(xi, X, x, draw_in, edge) -> list:
    """Facets (start, middle, end points) joined end to end into closed loops, each
    starting at its lexicographically smallest vertex (the same on any rank count).
    Each facet keeps its own three points: at a corner the conormal, and so the
    draw-in, differs between the two facets."""
    if not len(xi):
        return []
    scale = float(np.ptp(xi.reshape(-1, 2), axis=0).max()) or 1.0
    key = lambda point: tuple(np.round(point / scale, 8))    # noqa: E731
    ends = lambda f: sorted((key(xi[f, 0]), key(xi[f, 2])))  # noqa: E731
    at = {}
    for f in range(len(xi)):
        for end in (0, 2):
            at.setdefault(key(xi[f, end]), []).append(f)
    unused, loops = set(range(len(xi))), []
    while unused:
        first = min(unused, key=ends)
        here = min(key(xi[first, 0]), key(xi[first, 2]))
        rows, f = [], first
        while f is not None:
            unused.discard(f)
            order = [0, 1, 2] if key(xi[f, 0]) == here else [2, 1, 0]
            rows += [(f, i) for i in order]     # a vertex twice: its draw-in on either facet
            here = key(xi[f, order[2]])
            f = min((g for g in at[here] if g in unused), key=ends, default=None)   # a pinched vertex too
        fs, ps = np.array(rows).T
        X_loop = X[fs, ps]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X_loop, axis=0), axis=1))])
        loops.append({"s": s, "xi": xi[fs, ps], "X": X_loop, "x": x[fs, ps], "draw_in": draw_in[fs, ps],
                      "edge": [edge[f] for f in fs]})
    return loops


def _draw_in_summary(outline) -> dict | None:
    """None for a sheet without boundary (a closed surface)."""
    if not outline:
        return None
    d = np.concatenate([loop["draw_in"] for loop in outline])
    X = np.concatenate([loop["X"] for loop in outline])
    edges = [e for loop in outline for e in loop["edge"]]
    # Simpson's weights over each facet (its three points in a row of the loop)
    weight = np.concatenate([np.kron(loop["s"][2::3] - loop["s"][0::3], SIMPSON) for loop in outline])
    k = _first_largest(d, np.concatenate([loop["xi"] for loop in outline]))
    per_edge = {}
    for name in sorted(set(edges) - {""}):
        on = np.array([e == name for e in edges])
        values = d[on]
        per_edge[name] = {"max": float(values.max()), "min": float(values.min()),
                          "mean": float(np.sum(weight[on] * values) / np.sum(weight[on]))}
    return {"max": float(d[k]), "at_reference": X[k].tolist(), "min": float(d.min()), "per_edge": per_edge,
            "loops": len(outline), "length": float(sum(loop["s"][-1] for loop in outline))}


def outline_csv(outline) -> str:
    """The outline's points, one row each: loop, arc length s (reference), flat
    blank, reference and current point, draw-in, edge name."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["loop", "s", "xi_1", "xi_2", "X", "Y", "Z", "x", "y", "z", "draw_in", "edge"])
    for n, loop in enumerate(outline):
        for k in range(len(loop["s"])):
            writer.writerow([n, f"{loop['s'][k]:.9g}", *(f"{v:.9g}" for v in loop["xi"][k]),
                             *(f"{v:.9g}" for v in loop["X"][k]), *(f"{v:.9g}" for v in loop["x"][k]),
                             f"{loop['draw_in'][k]:.9g}", loop["edge"][k]])
    return buffer.getvalue()


# -- the picture ------------------------------------------------------------------------
def plot(drape: Drape, path) -> None:
    """Per pair of families the shear map on the flat blank; the outline before and
    after, seen along z; the draw-in along the outline."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import tri

    labels = list(drape.map_shear)
    fig, axes = plt.subplots(1, len(labels) + 2, figsize=(4.2 * (len(labels) + 2), 3.8), squeeze=False)
    axes = axes[0]
    cells = len(drape.map_xi)
    points = drape.map_xi.reshape(-1, 2)
    triangles = (SUBTRIANGLES[None, :, :] + 6 * np.arange(cells)[:, None, None]).reshape(-1, 3)
    mesh = tri.Triangulation(points[:, 0], points[:, 1], triangles)
    for ax, label in zip(axes, labels):
        image = ax.tripcolor(mesh, drape.map_shear[label].reshape(-1), shading="gouraud", cmap="viridis")
        where = drape.summary["shear_deg"][label]["flat"]
        ax.plot(*where, "rx", ms=8, label=f"largest {drape.summary['shear_deg'][label]['largest']:.1f} deg")
        ax.set_aspect("equal")
        ax.set_title(f"shear angle [{label}] on the flat blank", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        fig.colorbar(image, ax=ax, shrink=0.8, label="degrees")
    ax = axes[-2]
    for n, loop in enumerate(drape.outline):
        ax.plot(*loop["X"][:, :2].T, "k--", lw=1, label="before" if n == 0 else None)
        ax.plot(*loop["x"][:, :2].T, "C3-", lw=1.5, label="after" if n == 0 else None)
    ax.set_aspect("equal")
    ax.set_title("the outline, seen along z", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[-1]
    for n, loop in enumerate(drape.outline):
        ax.plot(loop["s"], loop["draw_in"], "-", label=f"loop {n}")
    ax.set_xlabel("arc length along the reference outline")
    ax.set_ylabel("draw-in")
    ax.set_title("draw-in along the outline", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, path)
    plt.close(fig)
