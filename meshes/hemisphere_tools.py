"""The tools of the hemisphere drape (demos/draping/hemisphere.toml) as closed surfaces.

``part = "punch"``: the sphere of radius ``R_p`` about the origin.  ``"die"``: a plate
``|x|, |y| <= extent``, ``-thickness <= z <= 0``, with a hole of radius ``R_d`` whose top
edge is rounded by the fillet ``r_f`` (so the flat top starts at ``R_d + r_f``).
``"holder"``: a plate ``0 <= z <= thickness`` with a hole of radius ``R_d + r_f``.
Triangles of about ``h`` on the curved faces and where the sheet can touch the
flat ones (within ``reach`` of the axis), ``h_far`` elsewhere; normals point out.
With ``margin``, each part is cut to ``x, y >= -margin`` after rounding (a quarter
model's tools, with room for the distance field's 3 spacings: a grid a quarter the size).
"""
from fenics_fibershell.discretisation.geometry import (MeshError, check_cells, curve_points, cut_to_quarter,
                                                      mesh_surfaces_by_field, option_number, volume_curves)

PARTS = ("punch", "die", "holder")


def check(part="punch", R_p=1.0, R_d=1.1, r_f=0.3, extent=3.0, thickness=1.0, reach=3.0, h=0.1, h_far=None,
          margin=None):
    """The options checked before gmsh sees them (MeshError naming the option)."""
    if part not in PARTS:
        raise MeshError(f"must be one of {', '.join(PARTS)}, got {part!r}", option="part")
    R_p, R_d, r_f = (option_number(k, v, above=0) for k, v in (("R_p", R_p), ("R_d", R_d), ("r_f", r_f)))
    extent = option_number("extent", extent, above=R_d + r_f)
    thickness = option_number("thickness", thickness, above=r_f)
    reach = option_number("reach", reach, above=0)
    h = option_number("h", h, above=0)
    h_far = h if h_far is None else option_number("h_far", h_far, above=0)
    margin = None if margin is None else option_number("margin", margin, above=0)
    check_cells("h", h, 40 * (R_p ** 2 + min(reach, extent) ** 2) / h ** 2)
    return {"part": part, "R_p": R_p, "R_d": R_d, "r_f": r_f, "extent": extent, "thickness": thickness,
            "reach": reach, "h": h, "h_far": h_far, "margin": margin}


def build(gmsh, part, R_p, R_d, r_f, extent, thickness, reach, h, h_far, margin):
    """Mesh the surface of ``part`` with the options :func:`check` returned."""
    occ = gmsh.model.occ
    if part == "punch":
        occ.addSphere(0, 0, 0, R_p)
    elif part == "die":
        plate = occ.addBox(-extent, -extent, -thickness, 2 * extent, 2 * extent, thickness)
        bore = occ.addCylinder(0, 0, -2 * thickness, 0, 0, 4 * thickness, R_d)
        [(_, die)], _ = occ.cut([(3, plate)], [(3, bore)])
        occ.synchronize()
        rim = [tag for tag in volume_curves(gmsh, die) if _is_circle_at(gmsh, tag, R_d, 0.0)]
        occ.fillet([die], rim, [r_f])
    else:
        plate = occ.addBox(-extent, -extent, 0, 2 * extent, 2 * extent, thickness)
        hole = occ.addCylinder(0, 0, -thickness, 0, 0, 3 * thickness, R_d + r_f)
        occ.cut([(3, plate)], [(3, hole)])
    occ.synchronize()
    if margin is not None:
        [(_, solid)] = gmsh.model.getEntities(3)
        cut_to_quarter(gmsh, solid, margin, 4 * (extent + thickness + R_p))
    # fine within `reach` of the axis on the faces the sheet touches, coarse elsewhere
    mesh_surfaces_by_field(gmsh, "Cylinder", {"Radius": reach, "VIn": h, "VOut": h_far, "ZCenter": 0.0,
                                              "ZAxis": 10 * (extent + thickness + R_p)})


def _is_circle_at(gmsh, curve, radius, z) -> bool:
    """Whether ``curve`` is the circle of ``radius`` about the z axis at height ``z``."""
    return all(abs((x * x + y * y) ** 0.5 - radius) < 1e-9 * radius and abs(w - z) < 1e-9 * radius
               for x, y, w in curve_points(gmsh, curve, (0.0, 0.3, 0.7)))
