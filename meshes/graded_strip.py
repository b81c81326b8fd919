"""Strip ``[0, L] x [0, b]`` with cells graded along x (geometric progression).

``n`` cells along the strip, the last ``ratio^(n-1)`` times as long as the
first (at ``x = 0``), ``m`` cells across: a mesh of stretched cells of every
aspect ratio, for the interior-penalty scale (docs/accuracy.md).  Physical
groups: surface 1 ``shell``; curves 1 ``bottom``, 2 ``right``, 3 ``top``,
4 ``left``.
"""

import math

from fenics_fibershell.discretisation.geometry import MeshError, check_cells, option_number


def check(length=10.0, width=1.0, n=32, m=1, ratio=1.08):
    """The options checked before gmsh sees them (MeshError naming the option)."""
    length = option_number("length", length, above=0)
    width = option_number("width", width, above=0)
    n = option_number("n", n, integer=True, at_least=1)
    m = option_number("m", m, integer=True, at_least=1)
    check_cells("m", m, 2.0 * n * m)
    check_cells("n", n, 2.0 * n * m)
    ratio = option_number("ratio", ratio, above=0)
    if abs((n - 1) * math.log(ratio)) > 600:
        raise MeshError(f"ratio^(n - 1) = {ratio!r}^{n - 1}: the cells' lengths would span more than "
                        "the floating-point range", option="ratio")
    return {"length": length, "width": width, "n": n, "m": m, "ratio": ratio}


def build(gmsh, length, width, n, m, ratio):
    """Mesh the strip with the options :func:`check` returned."""
    occ = gmsh.model.occ
    corners = [occ.addPoint(x, y, 0) for x, y in ((0, 0), (length, 0), (length, width), (0, width))]
    lines = [occ.addLine(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    surface = occ.addPlaneSurface([occ.addCurveLoop(lines)])
    occ.synchronize()
    mesh = gmsh.model.mesh
    mesh.setTransfiniteCurve(lines[0], n + 1, "Progression", ratio)
    mesh.setTransfiniteCurve(lines[2], n + 1, "Progression", 1.0 / ratio)   # top runs from x = L back to 0
    for side in (lines[1], lines[3]):
        mesh.setTransfiniteCurve(side, m + 1)
    mesh.setTransfiniteSurface(surface)
    gmsh.model.addPhysicalGroup(2, [surface], 1)
    gmsh.model.setPhysicalName(2, 1, "shell")
    for number, (name, line) in enumerate(zip(("bottom", "right", "top", "left"), lines), start=1):
        gmsh.model.addPhysicalGroup(1, [line], number)
        gmsh.model.setPhysicalName(1, number, name)
    mesh.generate(2)
