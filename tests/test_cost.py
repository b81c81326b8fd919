"""``fibershell bench cost`` takes one Newton iteration apart: its parts must be
the Jacobian the solver assembles, split without loss (tests, not timings)."""
import json

import pytest
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.studies import cost
from fenics_fibershell.discretisation import geometry

pytestmark = pytest.mark.serial


def test_the_parts_by_integral_type_add_up_and_the_stand_in_inserts_the_same_entries():
    """A form with cell, interior-facet and boundary integrals: the parts by type sum
    to the whole matrix (to round-off), and the one-point stand-in of each part
    inserts element matrices into the same entries (its sparsity is the part's;
    PETSc stores the zeros it is given, so the values do not matter)."""
    mesh = geometry.rectangle(MPI.COMM_SELF, [0, 0], [1, 1], [3, 3])
    V = compat.vector_space(mesh, 2)
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    x = ufl.SpatialCoordinate(mesh)
    n = ufl.FacetNormal(mesh)
    form = (ufl.inner(ufl.grad(u), ufl.grad(v)) * (1 + x[0]) * ufl.dx
            + ufl.inner(ufl.jump(ufl.grad(u), n), ufl.jump(ufl.grad(v), n)) * ufl.dS
            + ufl.inner(u, v) * x[1] * ufl.ds)
    parts = cost.by_integral_type(form)
    assert sorted(parts) == ["cell", "exterior_facet", "interior_facet"]
    whole = compat.create_matrix(compat.compile_form(form))
    compat.assemble_matrix_into(whole, [compat.compile_form(form)], [])
    total = whole.duplicate()

    def assembled(ufl_form, into=None):
        compiled = compat.compile_form(ufl_form)
        A = into if into is not None else compat.create_matrix(compiled)
        compat.assemble_matrix_into(A, [compiled], [])
        return A

    def pattern(A):
        return [tuple(A.getRow(i)[0]) for i in range(A.getSize()[0])]
    for kind, part in parts.items():
        total.axpy(1.0, assembled(part, whole.duplicate()))
        stand_in = cost.insertion_stand_in(part)
        assert [i.integral_type() for i in stand_in.integrals()] == [kind]
        assert pattern(assembled(stand_in)) == pattern(assembled(part)), kind
    total.axpy(-1.0, whole)
    assert total.norm() < 1e-13 * whole.norm()


def test_a_mixed_space_tangent_staged_in_csr_equals_petscs_insertion():
    """A mixed space's matrix (``compat.create_matrix``: AIJ, serially filled through
    DOLFINx's CSR matrix and one copy) equals the same forms inserted by PETSc into a
    plain duplicate, cell, interior-facet and boundary integrals and constrained rows
    included: the staging is exact, not close."""
    mesh = geometry.rectangle(MPI.COMM_SELF, [0, 0], [1, 2], [4, 6])
    W = compat.shell_space(mesh, 2, [("Lagrange", 1)])
    (u, q), (v, p) = ufl.split(ufl.TrialFunction(W)), ufl.split(ufl.TestFunction(W))
    x, n = ufl.SpatialCoordinate(mesh), ufl.FacetNormal(mesh)
    forms = [compat.compile_form(f) for f in (
        (ufl.inner(ufl.grad(u), ufl.grad(v)) * (1 + x[0]) + q * (v[0].dx(0) + v[1].dx(1)) + p * (u[0].dx(0) + u[1].dx(1))) * ufl.dx,
        ufl.inner(ufl.jump(ufl.grad(u), n), ufl.jump(ufl.grad(v), n)) * x[1] * ufl.dS,
        ufl.inner(u, v) * ufl.ds)]
    dofs, collapsed = compat.all_component_dofs(W, 1)
    bcs = [compat.dirichlet_bc(W, 1, dofs, compat.function(collapsed))]
    staged = compat.create_matrix(forms[1])
    plain = staged.duplicate()
    for A in (staged, plain):
        compat.assemble_matrix_into(A, forms, bcs, diagonal=2.0)
    assert compat._STAGING[staged.handle][0]() is staged and plain.handle not in compat._STAGING
    assert staged.norm() > 0
    plain.axpy(-1.0, staged)
    assert plain.norm() == 0.0


def test_the_study_writes_its_json_and_tables(tmp_path):
    """The picture frame (cells only, cheap to compile): the parts cover the
    solver's Jacobian to round-off, every time is positive and the table has a row
    per form (its three effects are one kernel group) and integral type."""
    out = tmp_path / "cost"
    doc = cost.study(out, log=lambda m: None, scenes={"picture_frame.toml": ((4, 4),)})
    stored = json.loads((out / "cost.json").read_text())
    row, = stored["rows"]
    assert row == json.loads(json.dumps(doc["rows"][0]))
    assert row["parts_cover_jacobian"] < 1e-13
    group = "fibre_angle[warp,weft] + fibre_stretch[warp] + fibre_stretch[weft]"
    assert [(q["effect"], q["integral"]) for q in row["parts"]] == [(group, "cells")]
    assert all(row[k] > 0 for k in ("iteration_s", "lu_s", "jacobian_s", "residual_s", "insertion_s"))
    assert row["kernels_by_integral_s"]["interior facets"] == row["kernels_by_integral_s"]["boundary edges"] == 0
    summary = (out / "summary.md").read_text()
    assert f"| {group} | cells | 6 |" in summary
