"""A gmsh mesh built on rank 0 is distributed whole and ghosted for interior
facets (run in both phases of ``make test``: serial and 2 ranks)."""
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.discretisation import geometry

comm = MPI.COMM_WORLD


def facet_lengths(mesh):
    """Total length of the interior facets (the C0-IP measure dS) and of the boundary."""
    one = ufl.as_ufl(1.0)
    return (compat.assemble_scalar(compat.compile_form(ufl.avg(one) * ufl.dS(domain=mesh))),
            compat.assemble_scalar(compat.compile_form(one * ufl.ds(domain=mesh))))


def test_gmsh_mesh_keeps_every_interior_facet_across_ranks():
    """The distributed annulus has the cells and the interior-facet length of the
    same mesh built on one rank alone: a facet between two ranks that only one of
    them saw would be missing from dS (GhostMode.none loses them silently)."""
    params = dict(inner_radius=1.0, outer_radius=2.0, h=0.3)
    mesh, _, _, _ = geometry.from_gmsh_script("annulus", comm, **params)
    alone, _, _, _ = geometry.from_gmsh_script("annulus", MPI.COMM_SELF, **params)
    cells = mesh.topology.index_map(2)
    assert cells.size_global == alone.topology.index_map(2).size_local
    (interior, boundary), (interior_alone, boundary_alone) = facet_lengths(mesh), facet_lengths(alone)
    assert abs(interior - interior_alone) < 1e-12 * interior_alone
    assert abs(boundary - boundary_alone) < 1e-12 * boundary_alone
    assert interior > 3 * boundary                   # the comparison is over many facets
    if comm.size > 1:
        assert cells.num_ghosts > 0, "no ghost cells: shared facets are not ghosted"

