"""Every call that depends on the DOLFINx version (0.5.2, Debian 12) lives here.

A port to a newer DOLFINx touches this file only.  The rest of the package
sees meshes, UFL expressions, and NumPy arrays.
"""
from __future__ import annotations

import logging

import numpy as np
import ufl
from mpi4py import MPI

import dolfinx
import dolfinx.fem
import dolfinx.io
import dolfinx.io.gmshio
import dolfinx.mesh

DOLFINX_VERSION = dolfinx.__version__

# FFCx 0.5 builds every kernel with cffi verbose=True, and setuptools' distutils
# then logs the gcc command lines at INFO on the root logger (resetting its
# level each time).  A filter on the root logger itself drops just those.
logging.getLogger().addFilter(lambda record: record.levelno >= logging.WARNING)

# Interior-facet integrals need ghosted shared facets: with GhostMode.none a
# 2-rank run silently loses facets (shared/notes/DOLFINX-0.5.2-FACTS.md).
GHOST_MODE = dolfinx.mesh.GhostMode.shared_facet


def rectangle_mesh(comm: MPI.Comm, p0, p1, n, diagonal: str = "right"):
    """Triangulated rectangle ``[p0, p1]`` in parameter space, ``n = (nx, ny)`` cells."""
    return dolfinx.mesh.create_rectangle(
        comm, [np.asarray(p0, float), np.asarray(p1, float)], list(n),
        dolfinx.mesh.CellType.triangle, GHOST_MODE,
        diagonal=getattr(dolfinx.mesh.DiagonalType, diagonal))


def gmsh_model_to_mesh(model, comm: MPI.Comm, rank: int = 0):
    """Distribute a gmsh model built on ``rank`` as a 2D parameter mesh.

    Returns ``(mesh, cell_tags, facet_tags)``.
    """
    return dolfinx.io.gmshio.model_to_mesh(model, comm, rank, gdim=2)


def vector_space(mesh, degree: int, dim: int = 3):
    """Continuous Lagrange space of ``dim``-vectors of ``degree`` on ``mesh``."""
    return dolfinx.fem.VectorFunctionSpace(mesh, ("Lagrange", degree), dim=dim)


def scalar_space(mesh, degree: int, family: str = "Lagrange"):
    """Scalar space of ``family`` and ``degree`` on ``mesh``."""
    return dolfinx.fem.FunctionSpace(mesh, (family, degree))


def num_local_cells(mesh) -> int:
    """Cells owned by this rank (ghosts excluded)."""
    return mesh.topology.index_map(mesh.topology.dim).size_local


def evaluate_at_reference_points(expr, mesh, points: np.ndarray) -> np.ndarray:
    """Values of UFL ``expr`` at reference-cell ``points`` (shape (p, 2)) in
    every locally owned cell; shape ``(cells, p) + expr.ufl_shape``."""
    compiled = dolfinx.fem.Expression(expr, np.asarray(points, float))
    cells = np.arange(num_local_cells(mesh), dtype=np.int32)
    values = compiled.eval(cells)
    return values.reshape((cells.size, points.shape[0]) + tuple(expr.ufl_shape))


def assemble_scalar(integrand_form) -> float:
    """Global value of a scalar UFL form (summed over ranks)."""
    mesh = integrand_form.ufl_domain().ufl_cargo()
    local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(integrand_form))
    return mesh.comm.allreduce(local, op=MPI.SUM)


def library_versions() -> dict:
    """Versions of the numerical stack, for result files and ``fibershell info``."""
    import basix
    import ffcx
    import petsc4py
    return {"dolfinx": DOLFINX_VERSION, "ufl": ufl.__version__, "ffcx": ffcx.__version__,
            "basix": basix.__version__, "petsc4py": petsc4py.__version__,
            "mpi4py": __import__("mpi4py").__version__, "numpy": np.__version__}


def function(V, name: str | None = None):
    """A finite-element function (coefficient vector) on space ``V``."""
    return dolfinx.fem.Function(V, name=name)


def interpolate_expression(function, expr) -> None:
    """Interpolate UFL ``expr`` into ``function`` at its element's interpolation points."""
    points = function.function_space.element.interpolation_points()
    function.interpolate(dolfinx.fem.Expression(expr, points))


def write_vtk(filename, mesh, functions, time: float = 0.0) -> None:
    """Write ``functions`` (all in one space) to ``filename`` (.pvd) as VTK Lagrange cells."""
    with dolfinx.io.VTKFile(mesh.comm, str(filename), "w") as vtk:
        vtk.write_function(list(functions), time)
