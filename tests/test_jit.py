"""Filling the JIT cache (``jit.fill_cache``): what it reports, and what keeps a
form's signature, and so its cache entry, the same from run to run."""
import pytest
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.discretisation import geometry, jit

comm = MPI.COMM_WORLD


def test_a_cold_compile_leaves_later_forms_signatures_unchanged(tmp_path):
    """FFCx gives a compiled form's mesh the equispaced coordinate element, in
    place.  Had the mesh not had it already, every form built after the first
    cold compile of a run would change signature, so the first run in an empty
    cache would store forms no later run finds (the drape recompiled in full)."""
    cache = MPI.COMM_WORLD.bcast(str(tmp_path), root=0)        # empty: this compile is cold
    mesh = geometry.rectangle(comm, [0, 0], [1, 1], [2, 2])
    x = ufl.SpatialCoordinate(mesh)
    before = (x[0] * ufl.dx(domain=mesh)).signature()
    compat.compile_form(x[1] * ufl.dx(domain=mesh), jit_params={"cache_dir": cache})
    assert "equispaced" in repr(mesh.ufl_domain().ufl_coordinate_element())
    assert (x[0] * ufl.dx(domain=mesh)).signature() == before


def test_a_repeated_form_is_compiled_once_and_charged_to_the_first(tmp_path):
    """Two equal forms (the same effect on two families): one compile, reported on
    the first; the repeat costs nothing and is not counted as compiled."""
    cache = MPI.COMM_WORLD.bcast(str(tmp_path), root=0)
    mesh = geometry.rectangle(comm, [0, 0], [1, 1], [2, 2])
    x = ufl.SpatialCoordinate(mesh)
    forms = [compat.expand(ufl.sin(x[0]) * x[1] * ufl.dx(domain=mesh)) for _ in range(2)]
    (seconds, compiled), repeat = jit.fill_cache(forms, comm, {"cache_dir": cache})
    assert compiled and seconds > 0 and repeat == (0.0, False)
    assert [c for _, c in jit.fill_cache(forms, comm, {"cache_dir": cache})] == [False, False]


def test_a_serial_run_compiles_in_forked_workers_into_the_shared_cache(tmp_path):
    """One rank shares the compile out over forked workers: every distinct form
    is compiled once, reported as compiled, and found by the next fill and by
    the load; the assembled values are those of the forms."""
    if comm.size > 1:
        return                       # ranks share the compile out themselves
    cache = str(tmp_path)
    mesh = geometry.rectangle(comm, [0, 0], [1, 1], [2, 2])
    x = ufl.SpatialCoordinate(mesh)
    forms = [compat.expand(x[0] ** k * ufl.dx(domain=mesh)) for k in (1, 2, 3)]
    filled = jit.fill_cache(forms, comm, {"cache_dir": cache}, workers=2)
    assert all(compiled and seconds > 0 for seconds, compiled in filled)
    assert [c for _, c in jit.fill_cache(forms, comm, {"cache_dir": cache}, workers=2)] == [False] * 3
    values = [compat.assemble_scalar(compat.compile_expanded(f, {"cache_dir": cache})) for f in forms]
    assert values == pytest.approx([1 / 2, 1 / 3, 1 / 4], rel=1e-14)
