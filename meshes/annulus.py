"""Annulus ``R_i <= |X| <= R_o`` in the Cartesian parametrisation (xi = (X, Y)).

Physical groups: surface 1 ``shell``; curves 1 ``inner``, 2 ``outer``,
and, for a sector (``angle < 2 pi``), 3 ``start`` (phi = 0) and 4 ``end``.
Second-order cells follow the circular edges.
"""
import math

from fenics_fibershell.discretisation.geometry import MeshError, check_cells, option_number


def check(inner_radius=1.0, outer_radius=2.0, angle=2 * math.pi, h=0.25, order=2):
    """The options checked before gmsh sees them (MeshError naming the option)."""
    inner_radius = option_number("inner_radius", inner_radius, above=0)
    outer_radius = option_number("outer_radius", outer_radius, above=0)
    if outer_radius <= inner_radius:
        raise MeshError(f"must exceed inner_radius = {inner_radius!r}, got {outer_radius!r}", option="outer_radius")
    angle = option_number("angle", angle, above=0, at_most=2 * math.pi)
    h = option_number("h", h, above=0)
    check_cells("h", h, 2.3 * angle / 2 * (outer_radius ** 2 - inner_radius ** 2) / h ** 2)
    order = option_number("order", order, integer=True, at_least=1, at_most=3)   # DOLFINx reads orders 1 to 3
    return {"inner_radius": inner_radius, "outer_radius": outer_radius, "angle": angle, "h": h, "order": order}


def build(gmsh, inner_radius, outer_radius, angle, h, order):
    """Mesh the annulus with the options :func:`check` returned."""
    occ = gmsh.model.occ
    if angle >= 2 * math.pi - 1e-12:
        outer = occ.addDisk(0, 0, 0, outer_radius, outer_radius)
        hole = occ.addDisk(0, 0, 0, inner_radius, inner_radius)
        [(_, surface)] = occ.cut([(2, outer)], [(2, hole)])[0]
    else:
        c = occ.addPoint(0, 0, 0)
        pts = [occ.addPoint(r * math.cos(t), r * math.sin(t), 0)
               for r, t in ((inner_radius, 0), (outer_radius, 0), (outer_radius, angle), (inner_radius, angle))]
        start = occ.addLine(pts[0], pts[1])
        outer_arc = occ.addCircleArc(pts[1], c, pts[2])
        end = occ.addLine(pts[2], pts[3])
        inner_arc = occ.addCircleArc(pts[3], c, pts[0])
        loop = occ.addCurveLoop([start, outer_arc, end, inner_arc])
        surface = occ.addPlaneSurface([loop])
        occ.remove([(0, c)])
    occ.synchronize()
    gmsh.model.addPhysicalGroup(2, [surface], 1)
    gmsh.model.setPhysicalName(2, 1, "shell")
    curves = {"inner": [], "outer": [], "start": [], "end": []}
    sector = angle < 2 * math.pi
    for dim, tag in gmsh.model.getBoundary([(2, surface)], oriented=False):
        lo, hi = gmsh.model.getParametrizationBounds(dim, tag)
        x, y, _ = gmsh.model.getValue(dim, tag, [0.5 * (lo[0] + hi[0])])
        r, t = math.hypot(x, y), math.atan2(y, x) % (2 * math.pi)
        if sector and min(t, 2 * math.pi - t) < 1e-6:
            curves["start"].append(tag)
        elif sector and abs(t - angle) < 1e-6:
            curves["end"].append(tag)
        elif r < 0.5 * (inner_radius + outer_radius):
            curves["inner"].append(tag)
        else:
            curves["outer"].append(tag)
    for number, (name, tags) in enumerate(curves.items(), start=1):
        if tags:
            gmsh.model.addPhysicalGroup(1, tags, number)
            gmsh.model.setPhysicalName(1, number, name)
    gmsh.option.setNumber("Mesh.CharacteristicLengthMax", h)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(order)
