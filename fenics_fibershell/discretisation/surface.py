"""Tools given as triangulated surfaces: read, checked, and turned into a smooth signed distance.

A mould comes as a surface mesh (STL, OBJ, a gmsh ``.msh`` or a script in
``meshes/``).  The distance to a triangulation is continuous, but its gradient,
the contact normal, jumps wherever the closest point crosses an edge, and
Newton then cycles between active sets.  So the signed distance is sampled on a
regular grid around the surface and represented by a tricubic B-spline, the
local quasi-interpolant of the samples (exact for cubic polynomials, so for a
plane; de Boor, "A Practical Guide to Splines", 2001, Ch. XII): ``phi``,
``grad phi`` and the Hessian are C^2, C^1 and C^0 everywhere, so the contact
force and its tangent are continuous (docs/contact.md, "Tools from surface meshes").

The samples are exact distances to the triangles (the closest point of each
candidate triangle, Ericson, "Real-Time Collision Detection", 2005, Sec. 5.1.5),
signed by the angle-weighted pseudo-normal of the closest feature (Baerentzen &
Aanaes, IEEE TVCG 11, 2005), which is exact for a closed, consistently oriented
surface and gives the side of the normals for an open one.  Only grid points
within ``band`` of the surface get a distance; the rest, and the band's own
values, are clamped to ``+-band``: the field is exact where contact happens and
says "far outside" or "far inside" elsewhere.  Positive is outside the body
(the side the triangles' normals point to).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

FORMATS = (".stl", ".obj", ".msh")
CHUNK = 10000            # grid points whose distances are computed together: bounds the memory of their pairs
DEGENERATE = 1e-10       # a triangle whose area is below this times the median edge squared
BAND_SPACINGS = 4        # `band = "auto"`: exact distances within this many grid spacings of the surface
# B-spline coefficients from samples, per axis: (-f_(i-1) + 8 f_i - f_(i+1)) / 6 reproduces cubic
# polynomials and sees only the neighbours, so a value of the field depends on the samples
# within 3 spacings: the clamping at the band's edge (4 spacings out) leaves the field
# within 1 spacing of the surface untouched
QUASI_INTERPOLANT = [-1.0 / 6.0, 8.0 / 6.0, -1.0 / 6.0]


class SurfaceError(ValueError):
    """A tool surface that cannot be read or is not fit to be a tool."""


@dataclass
class Surface:
    """A triangulated surface: ``points`` (n, 3) and ``triangles`` (m, 3), vertex indices."""
    points: np.ndarray
    triangles: np.ndarray

    @classmethod
    def read(cls, path: Path) -> "Surface":
        """The triangles of an STL, OBJ or gmsh ``.msh`` file (read by meshio)."""
        import meshio
        path = Path(path)
        if path.suffix.lower() not in FORMATS:
            raise SurfaceError(f"{path}: unknown surface format {path.suffix!r}; give one of {', '.join(FORMATS)}")
        if not path.is_file():
            raise SurfaceError(f"{path}: no such file")
        try:
            mesh = meshio.read(path)
        except Exception as e:          # meshio raises what its readers raise
            raise SurfaceError(f"{path}: cannot be read as a surface mesh: {' '.join(str(e).split())}") from None
        blocks = [c.data for c in mesh.cells if c.type == "triangle"]
        if not blocks:
            raise SurfaceError(f"{path}: holds no triangles")
        points = np.asarray(mesh.points, float)
        if points.shape[1] == 2:
            points = np.column_stack([points, np.zeros(len(points))])
        return cls(points, np.concatenate(blocks).astype(np.int64)).merged()

    @classmethod
    def from_gmsh(cls, gmsh) -> "Surface":
        """The first-order triangles of the current gmsh model's 2D mesh."""
        tags, coordinates, _ = gmsh.model.mesh.getNodes()
        types, _, nodes = gmsh.model.mesh.getElements(2)
        index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
        index[tags.astype(np.int64)] = np.arange(len(tags))
        triangles = [np.asarray(n, np.int64).reshape(-1, gmsh.model.mesh.getElementProperties(t)[3])[:, :3]
                     for t, n in zip(types, nodes) if gmsh.model.mesh.getElementProperties(t)[0].startswith("Triangle")]
        if not triangles:
            raise SurfaceError("the gmsh model holds no triangles")
        return cls(coordinates.reshape(-1, 3), index[np.concatenate(triangles)]).merged()

    @classmethod
    def from_gmsh_script(cls, name: str, options: dict) -> "Surface":
        """The surface ``meshes/<name>.py`` builds: its ``build(gmsh, **options)`` adds
        and meshes 2D entities in 3D (options checked first, by its ``check``)."""
        from fenics_fibershell import compat
        from fenics_fibershell.discretisation.geometry import MeshError, checked_script
        try:
            module, checked = checked_script(name, options)
        except MeshError as e:
            raise SurfaceError(str(e)) from None
        gmsh = compat.gmsh_start()
        try:
            with compat.gmsh_errors_raised(gmsh):
                gmsh.model.add(name)
                module.build(gmsh, **checked)
                return cls.from_gmsh(gmsh)
        except SurfaceError:
            raise
        except Exception as e:          # gmsh reports its errors as plain Exceptions
            raise SurfaceError(f"meshes/{name}.py: gmsh failed: {' '.join(str(e).split()) or type(e).__name__}") from None
        finally:
            compat.gmsh_stop(gmsh)

    @classmethod
    def load(cls, source: str, directory: Path, options: dict, scale: float = 1.0) -> "Surface":
        """A scene's tool surface: ``gmsh:<script>`` with its ``options``, else a file
        relative to ``directory``; coordinates multiplied by ``scale``."""
        if source.startswith("gmsh:"):
            surface = cls.from_gmsh_script(source[5:], options)
        else:
            surface = cls.read(Path(directory) / source)
        return cls(surface.points * scale, surface.triangles)

    def merged(self) -> "Surface":
        """Coincident vertices merged (an STL repeats every vertex in each triangle)
        and unused ones dropped."""
        scale = np.ptp(self.points, axis=0).max() or 1.0
        keys = np.round(self.points / (scale * 1e-9)).astype(np.int64)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        triangles = inverse.reshape(-1)[self.triangles]
        used, compact = np.unique(triangles, return_inverse=True)
        return Surface(self.points[first][used], compact.reshape(-1, 3))

    # -- checks ---------------------------------------------------------------
    @property
    def edge_lengths(self) -> np.ndarray:
        p = self.points[self.triangles]
        return np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2)

    def _normals(self) -> np.ndarray:
        p = self.points[self.triangles]
        return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])

    def _directed_edges(self) -> np.ndarray:
        t = self.triangles
        return np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])

    def _edge_counts(self) -> np.ndarray:
        """How many triangles share each (undirected) edge."""
        return np.unique(np.sort(self._directed_edges(), axis=1), axis=0, return_counts=True)[1]

    def check(self, closed: bool) -> None:
        """Refuse degenerate triangles, edges shared by more than two triangles or
        by two that disagree in orientation, and, with ``closed``, a surface with a
        boundary edge or whose normals point inwards."""
        areas = 0.5 * np.linalg.norm(self._normals(), axis=1)
        edge = float(np.median(self.edge_lengths))
        bad = np.flatnonzero(areas <= DEGENERATE * edge ** 2)
        if bad.size:
            raise SurfaceError(f"{bad.size} degenerate triangle(s) (zero area), the first is triangle {bad[0]}")
        counts = self._edge_counts()
        if (counts > 2).any():
            raise SurfaceError(f"{int((counts > 2).sum())} edge(s) shared by more than two triangles: not a surface")
        twice = np.unique(self._directed_edges(), axis=0, return_counts=True)[1]
        if (twice > 1).any():
            raise SurfaceError(f"the triangles' normals are not consistently oriented ({int((twice > 1).sum())} "
                               "edge(s) run the same way in both their triangles): orient them all outwards")
        if closed:
            open_edges = int((counts == 1).sum())
            if open_edges:
                raise SurfaceError(f"the surface is not closed ({open_edges} boundary edge(s)), so it has no inside")
            if self.volume <= 0.0:
                raise SurfaceError("the triangles' normals point into the body: orient them outwards")

    @property
    def volume(self) -> float:
        """The signed volume enclosed (positive for outward normals of a closed surface)."""
        p = self.points[self.triangles]
        return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)

    @property
    def is_closed(self) -> bool:
        return bool((self._edge_counts() == 2).all())

    # -- distances ------------------------------------------------------------
    def signed_distance(self, points: np.ndarray, reach: float) -> np.ndarray:
        """Exact signed distance from ``points`` (n, 3) to the surface where it is
        below ``reach``, else ``nan`` (positive on the normals' side).

        The distance to the triangle of a point's nearest centroid bounds its
        distance from above, so only triangles whose centroids lie within that
        bound plus ``radius`` (the largest centroid-to-vertex distance) can be closer."""
        from scipy.spatial import cKDTree
        p = self.points[self.triangles]
        centroids = p.mean(axis=1)
        radius = np.linalg.norm(p - centroids[:, None, :], axis=2).max()
        tree = cKDTree(centroids)
        # a point within `reach` of the surface is within reach + radius of the centroid of its closest triangle
        nearest, closest = tree.query(points, distance_upper_bound=reach + radius)
        result = np.full(len(points), np.nan)
        # in chunks: a point has hundreds of candidate triangles within reach + radius
        # (the hemisphere's punch at h = 0.025: 3.8 GB at once, 0.49 GB in chunks)
        candidates = np.flatnonzero(np.isfinite(nearest))
        for near in np.array_split(candidates, max(1, len(candidates) // CHUNK)):
            if near.size == 0:
                continue
            bound = self._closest(points, near, closest[near])[0] + radius
            pairs = cKDTree(points[near]).sparse_distance_matrix(tree, reach + radius, output_type="ndarray")
            keep = pairs["v"] <= bound[pairs["i"]]
            which = near[pairs["i"][keep]]
            distance, q, triangle, feature = self._closest(points, which, pairs["j"][keep])
            best = self._best(which, distance)
            side = np.einsum("ij,ij->i", points[near] - q[best], self._pseudo_normals(triangle[best], feature[best]))
            result[near] = np.where(side < 0.0, -distance[best], distance[best])
        return np.where(np.abs(result) <= reach, result, np.nan)

    def _closest(self, points, which, triangle):
        """Distance, closest point, triangle and feature of each pair (point ``which``, ``triangle``)."""
        triangle = np.asarray(triangle, np.int64)
        q, feature = _closest_on_triangles(points[which], self.points[self.triangles[triangle]])
        return np.linalg.norm(points[which] - q, axis=1), q, triangle, feature

    @staticmethod
    def _best(which, distance) -> np.ndarray:
        """Per point (``which`` sorted, each present), the index of its smallest ``distance``."""
        order = np.lexsort((distance, which))
        return order[np.r_[0, np.flatnonzero(np.diff(which[order])) + 1]]

    def _pseudo_normals(self, triangle, feature) -> np.ndarray:
        """Angle-weighted pseudo-normal of ``feature`` of each ``triangle``: 0 the face,
        1-3 the vertices, 4-6 the edges (0-1, 1-2, 2-0), as from :func:`_closest_on_triangles`."""
        face, vertex, edge_of = self._feature_normals
        out = face[triangle].copy()
        at_vertex = (feature >= 1) & (feature <= 3)
        out[at_vertex] = vertex[self.triangles[triangle[at_vertex], feature[at_vertex] - 1]]
        at_edge = feature >= 4
        out[at_edge] = edge_of[triangle[at_edge], feature[at_edge] - 4]
        return out

    @cached_property
    def _feature_normals(self):
        """Unit normals of the faces, angle-weighted ones of the vertices, and per
        triangle those of its three edges (the sum of their faces')."""
        p = self.points[self.triangles]
        n = self._normals()
        face = n / np.linalg.norm(n, axis=1)[:, None]
        vertex = np.zeros_like(self.points)
        for k in range(3):
            a, b = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
            cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
            np.add.at(vertex, self.triangles[:, k], np.arccos(np.clip(cos, -1.0, 1.0))[:, None] * face)
        vertex /= np.linalg.norm(vertex, axis=1)[:, None]
        # each edge's normal: the sum of its (one or two) faces' normals
        ends = np.sort(np.stack([self.triangles, np.roll(self.triangles, -1, axis=1)], axis=2), axis=2)
        keys, slot = np.unique(ends.reshape(-1, 2), axis=0, return_inverse=True)
        sums = np.zeros((len(keys), 3))
        np.add.at(sums, slot.reshape(-1), np.repeat(face, 3, axis=0))
        sums /= np.linalg.norm(sums, axis=1)[:, None]
        return face, vertex, sums[slot.reshape(-1, 3)]


def _closest_on_triangles(P, T):
    """Closest points ``q`` of triangles ``T`` (n, 3, 3) to points ``P`` (n, 3), pairwise,
    and the feature each lies on: 0 the face, 1-3 vertex 0-2, 4-6 edge 01, 12, 20
    (Ericson 2005, Sec. 5.1.5, vectorised)."""
    A, B, C = T[:, 0], T[:, 1], T[:, 2]
    ab, ac, ap, bp, cp = B - A, C - A, P - A, P - B, P - C

    def dot(u, v):
        return np.einsum("ij,ij->i", u, v)
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denominator = 1.0 / (va + vb + vc)
        regions = [  # (condition, feature, closest point), in Ericson's order of precedence
            ((d1 <= 0) & (d2 <= 0), 1, A),
            ((d3 >= 0) & (d4 <= d3), 2, B),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), 4, A + (d1 / (d1 - d3))[:, None] * ab),
            ((d6 >= 0) & (d5 <= d6), 3, C),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 6, A + (d2 / (d2 - d6))[:, None] * ac),
            ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), 5,
             B + ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[:, None] * (C - B)),
        ]
        q = A + (vb * denominator)[:, None] * ab + (vc * denominator)[:, None] * ac
    feature = np.zeros(len(P), dtype=np.int64)
    settled = np.zeros(len(P), dtype=bool)
    for condition, code, point in regions:
        take = condition & ~settled
        q[take], feature[take] = point[take], code
        settled |= take
    return q, feature


class DistanceField:
    """The tricubic B-spline quasi-interpolant of signed distances sampled on a regular grid.

    ``origin`` (3,) and ``spacing`` (length) place the grid of ``coefficients``;
    :meth:`evaluate` returns ``phi``, ``grad phi`` and the Hessian at any points.
    Outside the grid (less a stencil's width) the field is ``far`` with zero
    derivatives: no contact there."""

    def __init__(self, origin, spacing: float, coefficients: np.ndarray, band: float, far: float, summary=None):
        self.origin, self.spacing = np.asarray(origin, float), float(spacing)
        self.coefficients, self.band, self.far = coefficients, float(band), float(far)
        self.summary = summary or {}     # what result.json reports of the surface and the grid

    @classmethod
    def sample(cls, surface: Surface, spacing: float, band: float, comm=None) -> "DistanceField":
        """Sample ``surface``'s signed distance on a grid of ``spacing`` covering it
        and ``band`` around it; values clamped to ``+-band``, a point beyond the
        band signed as its nearest point within it.  With an MPI ``comm`` its ranks
        share the distance queries (every ``size``-th grid point each) and all get
        the whole field."""
        from scipy import ndimage
        start = time.perf_counter()
        margin = band + 3 * spacing
        lo = surface.points.min(axis=0) - margin
        shape = np.ceil((surface.points.max(axis=0) + margin - lo) / spacing).astype(int) + 1
        axes = [lo[i] + spacing * np.arange(shape[i]) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        rank, size = (comm.rank, comm.size) if comm is not None else (0, 1)
        values = np.empty(len(grid))
        mine = surface.signed_distance(grid[rank::size], band)
        for r, part in enumerate(comm.allgather(mine) if size > 1 else [mine]):
            values[r::size] = part
        values = values.reshape(shape)
        far = np.isnan(values)
        if far.all():
            raise SurfaceError("no grid point lies within the band of the surface: the spacing is too coarse")
        # a far point takes the side of its nearest band point (closed: inside or outside; open: which face)
        nearest = ndimage.distance_transform_edt(far, return_distances=False, return_indices=True)
        values[far] = band * np.sign(values[tuple(nearest[:, far])])
        values = np.clip(values, -band, band)
        coefficients = values
        for axis in range(3):          # the local quasi-interpolant: exact for cubics, blind to the clamp
            coefficients = ndimage.correlate1d(coefficients, QUASI_INTERPOLANT, axis=axis, mode="nearest")
        summary = {"triangles": len(surface.triangles), "closed": surface.is_closed,
                   "median_edge": float(np.median(surface.edge_lengths)), "grid_spacing": spacing,
                   "band": band, "grid_points": int(values.size),
                   "sampling_s": time.perf_counter() - start}
        return cls(lo, spacing, coefficients, band, band, summary)

    def evaluate(self, points: np.ndarray):
        """``(phi (n,), grad phi (n, 3), Hessian (n, 3, 3))`` at ``points`` (n, 3)."""
        points = np.asarray(points, float).reshape(-1, 3)
        n = len(points)
        phi, grad, hess = np.full(n, self.far), np.zeros((n, 3)), np.zeros((n, 3, 3))
        u = (points - self.origin) / self.spacing
        cell = np.floor(u).astype(np.int64)
        inside = np.all((cell >= 1) & (cell <= np.array(self.coefficients.shape) - 3), axis=1)
        for chunk in np.array_split(np.flatnonzero(inside), max(1, int(inside.sum()) // 20000)):
            if chunk.size:
                phi[chunk], grad[chunk], hess[chunk] = self._spline(cell[chunk], u[chunk] - cell[chunk])
        return phi, grad, hess

    def _spline(self, cell, t):
        wx, wy, wz = (_bspline_weights(t[:, i]) for i in range(3))      # each (value, d1, d2) of (n, 4)
        offsets = np.arange(-1, 3)
        i, j, k = (cell[:, a, None] + offsets for a in range(3))
        c = self.coefficients[i[:, :, None, None], j[:, None, :, None], k[:, None, None, :]]
        # the tensor product contracted one axis at a time: derivative orders (dx, dy, dz) up to 2 in all
        along_z = [np.einsum("nijk,nk->nij", c, w) for w in wz]
        along_zy = {(dy, dz): np.einsum("nij,nj->ni", along_z[dz], wy[dy])
                    for dy in range(3) for dz in range(3 - dy)}

        def derivative(dx, dy, dz):
            return np.einsum("ni,ni->n", along_zy[dy, dz], wx[dx]) / self.spacing ** (dx + dy + dz)
        phi = derivative(0, 0, 0)
        grad = np.stack([derivative(1, 0, 0), derivative(0, 1, 0), derivative(0, 0, 1)], axis=1)
        hess = np.empty((len(cell), 3, 3))
        for a in range(3):
            for b in range(a, 3):
                order = [0, 0, 0]
                order[a] += 1
                order[b] += 1
                hess[:, a, b] = hess[:, b, a] = derivative(*order)
        return phi, grad, hess


def _bspline_weights(t):
    """The cubic B-spline's weights of nodes ``i-1 .. i+2`` at ``t`` in [0, 1) and their
    first and second derivatives, each (n, 4)."""
    s = 1.0 - t
    value = np.stack([s ** 3, 3 * t ** 3 - 6 * t ** 2 + 4, -3 * t ** 3 + 3 * t ** 2 + 3 * t + 1, t ** 3], axis=1) / 6
    first = np.stack([-s ** 2, 3 * t ** 2 - 4 * t, -3 * t ** 2 + 2 * t + 1, t ** 2], axis=1) / 2
    second = np.stack([s, 3 * t - 2, 1 - 3 * t, t], axis=1)
    return value, first, second


def auto_spacing(surface: Surface) -> float:
    """The default grid spacing: the median edge of the tool's triangles (docs/contact.md:
    finer grids follow the facets, so their normals err more)."""
    return float(np.median(surface.edge_lengths))

