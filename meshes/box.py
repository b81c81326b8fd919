"""A closed box surface ``[x0, x1] x [y0, y1] x [z0, z1]`` (a rigid tool: a table, a stop, a
blank holder), triangulated with edges of about ``h``; the triangles' normals point out."""
from fenics_fibershell.discretisation.geometry import MeshError, check_cells, option_number


def check(corner=(-1.0, -1.0, -1.0), opposite=(1.0, 1.0, 0.0), h=0.25):
    """The options checked before gmsh sees them (MeshError naming the option)."""
    if len(corner) != 3 or len(opposite) != 3:
        raise MeshError("corner and opposite must be points [x, y, z]", option="corner" if len(corner) != 3 else "opposite")
    corner = [option_number("corner", c) for c in corner]
    opposite = [option_number("opposite", c) for c in opposite]
    if any(b <= a for a, b in zip(corner, opposite)):
        raise MeshError(f"must exceed corner = {corner} in every coordinate, got {opposite}", option="opposite")
    h = option_number("h", h, above=0)
    sides = [b - a for a, b in zip(corner, opposite)]
    check_cells("h", h, 4 * (sides[0] * sides[1] + sides[1] * sides[2] + sides[0] * sides[2]) / h ** 2)
    return {"corner": corner, "opposite": opposite, "h": h}


def build(gmsh, corner, opposite, h):
    """Mesh the box's faces with the options :func:`check` returned."""
    gmsh.model.occ.addBox(*corner, *(b - a for a, b in zip(corner, opposite)))
    gmsh.model.occ.synchronize()
    gmsh.option.setNumber("Mesh.CharacteristicLengthMax", h)
    gmsh.model.mesh.generate(2)
