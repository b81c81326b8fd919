"""Reference maps ``X(xi)`` and parameter meshes.

The shell is meshed in its 2D parameter domain and mapped into R^3 by an
analytic reference map (DOLFINx 0.5.2 cannot take Hessians on manifold
meshes).  Maps take the parameter coordinates ``xi`` (a UFL 2-vector, usually
``ufl.SpatialCoordinate(mesh)``) and return a UFL 3-vector; lengths are in the
units of the scene.
"""
from __future__ import annotations

import importlib.util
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
    """A mesh that cannot be built or read (raised on every rank)."""


def from_gmsh_script(name: str, comm: MPI.Comm = MPI.COMM_WORLD, **params):
    """Build the parameter mesh of ``meshes/<name>.py`` on rank 0 and distribute it.

    The script defines ``build(gmsh, **params)``, which adds 2D entities and
    physical groups to the current gmsh model and meshes it.  Returns
    ``(mesh, cell_tags, facet_tags, edge names -> facet tags)``.
    """
    path = MESH_SCRIPTS / f"{name}.py"
    if not path.is_file():
        raise MeshError(f"no gmsh script {path}")

    def build(gmsh):
        spec = importlib.util.spec_from_file_location(f"fibershell_mesh_{name}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        gmsh.model.add(name)
        module.build(gmsh, **params)
    return _distribute(build, f"gmsh script {path}", comm)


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
    import gmsh
    error, names = None, None
    if comm.rank == 0:
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        try:
            build(gmsh)
            if gmsh.model.mesh.getNodes()[0].size == 0 or not gmsh.model.getPhysicalGroups(2):
                error = f"{label} holds no mesh (no nodes, or no physical surface)"
            names = {gmsh.model.getPhysicalName(1, tag): tag for _, tag in gmsh.model.getPhysicalGroups(1)}
        except Exception as e:              # gmsh reports unreadable files as plain Exceptions
            error = f"{label}: {e}"
        if error:
            gmsh.finalize()
    error, names = comm.bcast((error, names), root=0)
    if error:
        raise MeshError(error)
    try:
        return (*compat.gmsh_model_to_mesh(gmsh.model, comm, rank=0), names)
    finally:
        if comm.rank == 0:
            gmsh.finalize()
