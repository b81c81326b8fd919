"""The tools of the double-dome drape (demos/draping/double_dome.toml) as closed surfaces.

The double dome of the woven-composites benchmark exercise is a punch of two domes
joined by a saddle, formed through a die whose opening follows it, with a blank
holder on the flange.  Its published drawing was not reachable here, so these
proportions are ours (docs/draping.md, "The double dome"); lengths in dome radii.

``part = "punch"``: two spheres of radius ``R_p`` about ``(+-c, 0, 0)``, fused, the
concave circle where they meet rounded by the saddle fillet ``r_s``.
``"die"``: a plate ``-thickness <= z <= 0`` whose opening is the union of two discs
of radius ``R_d`` about ``(+-c, 0)``, its two waists rounded in plan by ``r_w``, and
the opening's top edge rounded by the fillet ``r_f``.
``"holder"``: a plate ``0 <= z <= thickness`` whose opening is the die's grown by
``r_f`` (where the die's flat top starts), its bottom edge rounded by ``r_h``.
Each part is cut to ``x, y >= -margin`` (the quarter the scene models, with room
for the distance field's 3 spacings), the punch also to ``z <= margin`` (the sheet
stays below its domes' equator), after rounding, so that the cut's sharp edges
are away from the sheet and the distance grid covers little else.  Triangles of about ``h`` within ``reach`` of the
origin in x and y, ``h_far`` elsewhere; normals point out.
"""
from fenics_fibershell.discretisation.geometry import (MeshError, check_cells, curve_points, cut_to_quarter,
                                                      mesh_surfaces_by_field, option_number, volume_curves)

PARTS = ("punch", "die", "holder")


def check(part="punch", R_p=1.0, c=0.75, r_s=0.4, R_d=1.1, r_w=0.8, r_f=0.3, r_h=0.2, extent=3.05,
          thickness=0.6, margin=0.3, reach=None, h=0.1, h_far=None):
    """The options checked before gmsh sees them (MeshError naming the option)."""
    if part not in PARTS:
        raise MeshError(f"must be one of {', '.join(PARTS)}, got {part!r}", option="part")
    R_p = option_number("R_p", R_p, above=0)
    c = option_number("c", c, above=0)
    if not c < R_p:
        raise MeshError(f"must be < R_p = {R_p} (the domes must overlap), got {c!r}", option="c")
    R_d = option_number("R_d", R_d, above=R_p)
    r_s, r_f, r_h = (option_number(k, v, above=0) for k, v in (("r_s", r_s), ("r_f", r_f), ("r_h", r_h)))
    r_w = option_number("r_w", r_w, above=r_f + r_h)          # the holder's waist radius r_w - r_f holds r_h
    margin = option_number("margin", margin, above=0)
    outline = c + R_d + r_f + r_h                              # the opening's reach in x, rims included
    extent = option_number("extent", extent, above=outline)
    thickness = option_number("thickness", thickness, above=r_f + r_h)
    reach = extent if reach is None else option_number("reach", reach, above=0)
    h = option_number("h", h, above=0)
    h_far = h if h_far is None else option_number("h_far", h_far, above=0)
    check_cells("h", h, 8 * (R_p + c) ** 2 / h ** 2 + 4 * min(reach, extent) ** 2 / h ** 2)
    return {"part": part, "R_p": R_p, "c": c, "r_s": r_s, "R_d": R_d, "r_w": r_w, "r_f": r_f, "r_h": r_h,
            "extent": extent, "thickness": thickness, "margin": margin, "reach": reach, "h": h, "h_far": h_far}


def build(gmsh, part, R_p, c, r_s, R_d, r_w, r_f, r_h, extent, thickness, margin, reach, h, h_far):
    """Mesh the surface of ``part`` with the options :func:`check` returned."""
    occ = gmsh.model.occ
    size = 2 * (extent + thickness + R_p + c)
    if part == "punch":
        [(_, punch)], _ = occ.fuse([(3, occ.addSphere(c, 0, 0, R_p))], [(3, occ.addSphere(-c, 0, 0, R_p))])
        occ.synchronize()
        saddle = [e for e in volume_curves(gmsh, punch) if _on_plane_x0(gmsh, e)]
        [(_, solid)] = occ.fillet([punch], saddle, [r_s])
    else:
        grow = 0.0 if part == "die" else r_f
        z0, rim_z, rim_r = (-thickness, 0.0, r_f) if part == "die" else (0.0, 0.0, r_h)
        plate = occ.addBox(-extent, -extent, z0, 2 * extent, 2 * extent, thickness)
        solid = _cut_opening(gmsh, plate, c, R_d + grow, r_w - grow, z0 - thickness, 3 * thickness)
        rim = [e for e in volume_curves(gmsh, solid) if _at_height(gmsh, e, rim_z) and _inside(gmsh, e, 0.99 * extent)]
        [(_, solid)] = occ.fillet([solid], rim, [rim_r])
    cut_to_quarter(gmsh, solid, margin, size, top=margin if part == "punch" else None)
    mesh_surfaces_by_field(gmsh, "Box", {"VIn": h, "VOut": h_far, "XMin": -2 * margin, "XMax": reach,
                                         "YMin": -2 * margin, "YMax": reach, "ZMin": -size, "ZMax": size})


def _cut_opening(gmsh, plate, c, radius, waist, z, height):
    """``plate`` less the prism over two discs of ``radius`` about ``(+-c, 0)``, the
    waists where they meet rounded in plan by ``waist``."""
    occ = gmsh.model.occ
    [(_, bore)], _ = occ.fuse([(3, occ.addCylinder(c, 0, z, 0, 0, height, radius))],
                              [(3, occ.addCylinder(-c, 0, z, 0, 0, height, radius))])
    occ.synchronize()
    waists = [e for e in volume_curves(gmsh, bore) if _on_plane_x0(gmsh, e)]
    [(_, bore)] = occ.fillet([bore], waists, [waist])
    [(_, solid)], _ = occ.cut([(3, plate)], [(3, bore)])
    occ.synchronize()
    return solid


def _on_plane_x0(gmsh, curve) -> bool:
    return all(abs(x) < 1e-9 for x, _, _ in curve_points(gmsh, curve))


def _at_height(gmsh, curve, z) -> bool:
    return all(abs(w - z) < 1e-9 for _, _, w in curve_points(gmsh, curve))


def _inside(gmsh, curve, half_width) -> bool:
    """Whether ``curve`` lies strictly inside the square ``|x|, |y| < half_width``."""
    return all(max(abs(x), abs(y)) < half_width for x, y, _ in curve_points(gmsh, curve))

