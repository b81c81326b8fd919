"""The fields of a state written for ParaView: displacement, fibre measures, stresses, contact.

Every field is interpolated into the displacement's Lagrange space and written as
VTK Lagrange cells (:func:`compat.write_vtk`), so ParaView shows the curved P2/P3
cells as they are.
"""
from __future__ import annotations

from pathlib import Path

from fenics_fibershell import compat
from fenics_fibershell.run import draping


def state_fields(model):
    """``(vector fields, scalar fields)`` to write: the displacement and the fibre
    directions; per family stretch and curvatures; the draping fields
    (:func:`draping.fields`: shear angles, compression); the stress and couple
    components tau^ab, M0^ab, Mbar0_i^ab (per reference area, e:consticomoo)."""
    p, kin = model.problem, model.kin
    scalars = {}
    for name, k in model.family_index.items():
        f = kin.fibres[k]
        scalars.update({f"stretch[{name}]": f.lam, f"kappa_n[{name}]": f.kappa_n,
                        f"kappa_g[{name}]": f.kappa_g, f"tau_g[{name}]": f.tau_g})
    directions, drape = draping.fields(model)
    scalars.update(drape)
    tensors = {"tau": sum(e.tau for e in p.effects)}
    couples = [e.M0 for e in p.effects if e.M0 is not None]
    if couples:
        tensors["M0"] = sum(couples)
    for name, k in model.family_index.items():
        in_plane = [e.Mbar0 for e in p.effects if e.Mbar0 is not None and e.fibre is kin.fibres[k]]
        if in_plane:
            tensors[f"Mbar0[{name}]"] = sum(in_plane)
    for label, T in tensors.items():
        base, _, fam = label.partition("[")
        for a, b in ((0, 0), (0, 1), (1, 1)):
            scalars[f"{base}^{a + 1}{b + 1}" + (f"[{fam}" if fam else "")] = T[a, b]
    interpolated = compat.interpolate_fields(model.mesh, p.degree, {**directions, **scalars})
    return [p.displacement(), *interpolated[:len(directions)]], interpolated[len(directions):]


def contact_fields(model) -> list:
    """Per tool the contact pressure (force per current area, >= 0) and the gap
    ``-d`` (length; < 0 where the sheet penetrates), on the displacement's nodes."""
    p, named = model.problem, {}
    for tool in p.tools:
        tool.refresh(nodes=True)
        named[f"contact_pressure[{tool.name}]"] = tool.at_nodes(tool.force_density / model.kin.J, p.degree)
        named[f"gap[{tool.name}]"] = tool.at_nodes(-tool.penetration, p.degree)
    return compat.interpolate_fields(model.mesh, p.degree, named)


def write_fields(model, directory, motion=(), modes=(), buckling=()):
    """:func:`state_fields` as VTK Lagrange cells: ``directory/displacement.pvd`` (with
    the fibre directions) and, if there are any, ``directory/fibres.pvd``; with tools ``contact.pvd``
    (:func:`contact_fields`); a dynamic run's ``motion`` (``(t, displacement)``
    pairs) as ``motion.pvd``; mode shapes ``modes.pvd`` and ``buckling_modes.pvd``
    (the mode number as time).  Collective: every rank calls it."""
    directory = Path(directory)
    vector, scalars = state_fields(model)
    compat.write_vtk(directory / "displacement.pvd", model.mesh, vector)
    if scalars:
        compat.write_vtk(directory / "fibres.pvd", model.mesh, scalars)
    if model.problem.tools:
        compat.write_vtk(directory / "contact.pvd", model.mesh, contact_fields(model))
    if motion:
        compat.write_vtk_series(directory / "motion.pvd", model.mesh, [(t, [u]) for t, u in motion])
    for name, shapes in (("modes", modes), ("buckling_modes", buckling)):
        if shapes:
            compat.write_vtk_series(directory / f"{name}.pvd", model.mesh, [(k + 1, [u]) for k, u in enumerate(shapes)])
