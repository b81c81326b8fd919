"""Reference maps ``X(xi)`` and parameter meshes.

The shell is meshed in its 2D parameter domain and mapped into R^3 by an
analytic reference map (DOLFINx 0.5.2 cannot take Hessians on manifold
meshes).  Maps take the parameter coordinates ``xi`` (a UFL 2-vector, usually
``ufl.SpatialCoordinate(mesh)``) and return a UFL 3-vector; lengths are in the
units of the scene.
"""
from __future__ import annotations

import difflib
import importlib.util
import inspect
import math
from pathlib import Path

import ufl
from mpi4py import MPI

from fenics_fibershell import compat

MESH_SCRIPTS = Path(__file__).resolve().parents[2] / "meshes"


def plane(xi):
    """Flat sheet, Cartesian parametrisation: ``X = (xi^1, xi^2, 0)``."""
    return ufl.as_vector((xi[0], xi[1], 0.0))


def polar(xi):
    """Flat sheet, polar parametrisation ``xi = (R, phi)``: ``X = (R cos phi, R sin phi, 0)``."""
    return ufl.as_vector((xi[0] * ufl.cos(xi[1]), xi[0] * ufl.sin(xi[1]), 0.0))


def cylinder(radius: float):
    """Cylinder of ``radius`` about the e_2 axis, arc-length parametrised:
    ``X = (R sin(xi^1/R), xi^2, R cos(xi^1/R))``; ``N`` points outward, ``B_11 = -1/R``."""
    def X(xi):
        t = xi[0] / radius
        return ufl.as_vector((radius * ufl.sin(t), xi[1], radius * ufl.cos(t)))
    return X


def sphere(radius: float):
    """Sphere of ``radius``, ``xi = (phi, theta)`` longitude and latitude in radians:
    ``X = R (cos theta cos phi, cos theta sin phi, sin theta)``; ``N`` points outward."""
    def X(xi):
        phi, theta = xi[0], xi[1]
        return radius * ufl.as_vector((ufl.cos(theta) * ufl.cos(phi),
                                       ufl.cos(theta) * ufl.sin(phi), ufl.sin(theta)))
    return X


def rectangle(comm: MPI.Comm, p0, p1, n, diagonal: str = "right"):
    """Triangle mesh of the parameter rectangle ``[p0, p1]`` with ``n = (nx, ny)`` cells."""
    return compat.rectangle_mesh(comm, p0, p1, n, diagonal)


class MeshError(ValueError):
    """A mesh that cannot be built or read (raised on every rank).  ``option``
    names the gmsh script's option at fault, where one is."""

    def __init__(self, message, option=None):
        super().__init__(message)
        self.option = option


MAX_CELLS = 10_000_000       # a gmsh script refuses options that would give more cells than this


def option_number(name: str, value, integer: bool = False, above=None, at_least=None, at_most=None):
    """``value`` of a gmsh script's option ``name``, checked before gmsh sees it:
    a finite number (an integer if ``integer``) ``> above``, ``>= at_least``,
    ``<= at_most``; else :class:`MeshError` naming the option."""
    kinds = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds):
        raise MeshError(f"must be {'an integer' if integer else 'a number'}, got {value!r}", option=name)
    if not math.isfinite(value):
        raise MeshError(f"must be finite, got {value!r}", option=name)
    if above is not None and not value > above:
        raise MeshError(f"must be > {above}, got {value!r}", option=name)
    if at_least is not None and not value >= at_least:
        raise MeshError(f"must be >= {at_least}, got {value!r}", option=name)
    if at_most is not None and not value <= at_most:
        raise MeshError(f"must be <= {at_most}, got {value!r}", option=name)
    return value if integer else float(value)


def check_cells(name: str, value, cells: float):
    """Refuse option ``name`` = ``value`` if the mesh would have about ``cells`` > MAX_CELLS cells."""
    if cells > MAX_CELLS:
        raise MeshError(f"{value!r} gives about {cells:.3g} cells (more than {MAX_CELLS:.0e}): "
                        "a mistake, or a mesh too large to solve on", option=name)


def volume_curves(gmsh, volume) -> list:
    """The tags of the curves bounding the gmsh ``volume`` (synchronised model), sorted."""
    faces = gmsh.model.getBoundary([(3, volume)], oriented=False)
    return sorted({tag for _, tag in gmsh.model.getBoundary(faces, combined=False, oriented=False)})


def curve_points(gmsh, curve, fractions=(0.0, 0.3, 0.7, 1.0)) -> list:
    """Points ``(x, y, z)`` of ``curve`` at ``fractions`` of its parameter range (to
    tell a tool's edges apart by where they lie)."""
    lo, hi = gmsh.model.getParametrizationBounds(1, curve)
    return [gmsh.model.getValue(1, curve, [lo[0] + f * (hi[0] - lo[0])]) for f in fractions]


def cut_to_quarter(gmsh, volume, margin: float, size: float, top=None) -> None:
    """Keep of the gmsh ``volume`` the part ``x, y >= -margin`` (and ``z <= top``): a
    quarter model's tool, ``margin`` beyond its symmetry planes; the volume lies
    within ``size - margin`` of the origin."""
    occ = gmsh.model.occ
    top = size if top is None else top
    occ.intersect([(3, volume)], [(3, occ.addBox(-margin, -margin, -size, size, size, size + top))])
    occ.synchronize()


def mesh_surfaces_by_field(gmsh, kind: str, settings: dict) -> None:
    """Mesh the current gmsh model's surfaces with triangle sizes from one size field
    of ``kind`` (``"Box"``, ``"Cylinder"``: its ``settings``, e.g. ``VIn``/``VOut``)
    alone, not from the points, the curvature or the boundaries (a tool's surface)."""
    field = gmsh.model.mesh.field
    tag = field.add(kind)
    for key, value in settings.items():
        field.setNumber(tag, key, value)
    field.setAsBackgroundMesh(tag)
    for source in ("MeshSizeFromPoints", "MeshSizeFromCurvature", "MeshSizeExtendFromBoundary"):
        gmsh.option.setNumber(f"Mesh.{source}", 0)
    gmsh.model.mesh.generate(2)


def _load_script(name: str):
    path = MESH_SCRIPTS / f"{name}.py"
    if not path.is_file():
        raise MeshError(f"no gmsh script {path}")
    spec = importlib.util.spec_from_file_location(f"fibershell_mesh_{name}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as e:
        raise MeshError(f"gmsh script {path} cannot be loaded: {type(e).__name__}: {e}") from None
    if not callable(getattr(module, "build", None)):
        raise MeshError(f"gmsh script {path} defines no build(gmsh, **options)")
    return module


def gmsh_script_options(name: str, options: dict) -> dict:
    """The options of ``meshes/<name>.py`` checked (by its ``check(**options)``,
    which returns them with its defaults filled in, where it has one) before
    gmsh sees them; :class:`MeshError` naming the option at fault."""
    return _checked_options(_load_script(name), name, options)


def _checked_options(module, name: str, options: dict) -> dict:
    check = getattr(module, "check", None)
    taker = check if callable(check) else module.build
    parameters = inspect.signature(taker).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in parameters.values()):
        known = [k for k, p in parameters.items() if p.kind is p.KEYWORD_ONLY
                 or p.kind is p.POSITIONAL_OR_KEYWORD and k != "gmsh"]
        for key in options:
            if key not in known:
                close = difflib.get_close_matches(key, known, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise MeshError(f"unknown option of meshes/{name}.py{hint}; known: {', '.join(known)}", option=key)
    if not callable(check):
        return dict(options)
    try:
        return check(**options)
    except MeshError:
        raise
    except (TypeError, ValueError) as e:
        raise MeshError(f"meshes/{name}.py: {e}") from None


def checked_script(name: str, options: dict) -> tuple:
    """``(module, checked options)`` of ``meshes/<name>.py`` (:func:`gmsh_script_options`)."""
    module = _load_script(name)
    return module, _checked_options(module, name, options)


def from_gmsh_script(name: str, comm: MPI.Comm = MPI.COMM_WORLD, **params):
    """Build the parameter mesh of ``meshes/<name>.py`` on rank 0 and distribute it.

    The script defines ``build(gmsh, **params)``, which adds 2D entities and
    physical groups to the current gmsh model and meshes it, and may define
    ``check(**params)``, which checks them (:func:`gmsh_script_options`).
    Returns ``(mesh, cell_tags, facet_tags, edge names -> facet tags)``.
    """
    module, checked = checked_script(name, params)       # on every rank: each raises the same error

    def build(gmsh):
        gmsh.model.add(name)
        module.build(gmsh, **checked)
    return _distribute(build, f"gmsh script {MESH_SCRIPTS / f'{name}.py'}", comm)


def from_msh_file(path, comm: MPI.Comm = MPI.COMM_WORLD):
    """Read a gmsh ``.msh`` file (2D, with named physical curves) on rank 0 and
    distribute it; returns what :func:`from_gmsh_script` returns."""
    path = Path(path)
    if not path.is_file():
        raise MeshError(f"no mesh file {path}")
    return _distribute(lambda gmsh: gmsh.open(str(path)), f"mesh file {path}", comm)


def _distribute(build, label, comm):
    """Run ``build(gmsh)`` on rank 0, check the result, and distribute the mesh.
    Errors are raised on every rank (no rank is left waiting)."""
    error, names, option = None, None, None
    gmsh = compat.gmsh_start() if comm.rank == 0 else None
    if comm.rank == 0:
        try:
            with compat.gmsh_errors_raised(gmsh):
                build(gmsh)
            if gmsh.model.mesh.getNodes()[0].size == 0 or not gmsh.model.getPhysicalGroups(2):
                error = f"{label} holds no mesh (no nodes, or no physical surface)"
            names = {gmsh.model.getPhysicalName(1, tag): tag for _, tag in gmsh.model.getPhysicalGroups(1)}
        except MeshError as e:              # a script's own check of its options
            error, option = str(e), e.option
        except Exception as e:              # gmsh reports its errors as plain Exceptions
            error = f"{label}: gmsh failed: {' '.join(str(e).split()) or type(e).__name__}"
        if error:
            compat.gmsh_stop(gmsh)
    error, names, option = comm.bcast((error, names, option), root=0)
    if error:
        raise MeshError(error, option=option)
    try:
        return (*compat.gmsh_model_to_mesh(gmsh.model if gmsh else None, comm, rank=0), names)
    finally:
        if comm.rank == 0:
            compat.gmsh_stop(gmsh)
