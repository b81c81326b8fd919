"""The interior-penalty variants (``c1.VARIANTS``): the symmetric one is what it
claims, and it gains the duality order (docs/accuracy.md, "Interior-penalty variants")."""
import math

import pytest
from mpi4py import MPI
from petsc4py import PETSc

from fenics_fibershell.solvers import solver
from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import SceneError
from fenics_fibershell.run.simulation import Simulation
from scenes import variant

comm = MPI.COMM_WORLD
quiet = {"log": lambda m: None}


def tangent_asymmetry(interior_penalty) -> float:
    """``|K - K^T| / |K|`` (Frobenius) of the Scordelis-Lo roof's tangent at the
    reference state, P3 on 4 x 4 cells."""
    sim = Simulation(variant("scordelis_lo.toml", {"discretisation.degree": 3, "geometry.cells": [4, 4],
                                                   "discretisation.interior_penalty": interior_penalty}),
                     comm, **quiet)
    p = sim.model.problem
    p.compile()
    solver.assemble_jacobian(p)
    transposed = p.A.transpose(PETSc.Mat())
    transposed.axpy(-1.0, p.A, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    asymmetry = transposed.norm() / p.A.norm()
    transposed.destroy()
    return asymmetry


def test_the_lagged_tangent_is_symmetric_at_the_reference_state():
    """The symmetrising term is the transpose of the consistency term's
    linearisation: about the stress-free reference the ``lagged`` tangent is the
    symmetric (SIPG) one to round-off (measured 1.0e-16), the incomplete one is
    not (the missing transpose of the consistency term: measured 5.4e-3)."""
    assert tangent_asymmetry("lagged") < 1e-12
    assert tangent_asymmetry("incomplete") > 1e-3


@pytest.mark.serial
def test_pure_bending_p3_converges_at_order_four_with_the_symmetric_edges():
    """Large-rotation pure bending (exact solution, ERRATA 3), P3, the default
    (``lagged``) edge terms: tip deflection errors 1.1e-7, 7.5e-9, 4.9e-10 on
    4x2, 8x4, 16x8 (orders 3.88, 3.94; Brenner & Sung's h^(k+1) = h^4).  The
    clamped edge carries the moment, so this needs its symmetrising term in the
    conjugate couple of ``n . j`` (with all of ``j`` the order was 2.9) and its
    exact penalty derivative; each order must reach 3.5."""
    errors = []
    for cells in ([4, 2], [8, 4], [16, 8]):
        sc = variant("pure_bending.toml", {"geometry.cells": cells})
        assert sc["discretisation"]["degree"] == 3 and sc["discretisation"]["interior_penalty"] == "auto"
        result = Simulation(sc, comm, **quiet).run()
        assert result["status"] == "ok"
        exact = verify.pure_bending_reference(sc, 1.0)["tip_u3"]
        errors.append(abs(result["outputs"]["tip_u3"] - exact) / abs(exact))
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert min(orders) >= 3.5, (errors, orders)


def test_an_unknown_variant_names_the_key():
    with pytest.raises(SceneError, match="discretisation.interior_penalty"):
        variant("scordelis_lo.toml", {"discretisation.interior_penalty": "sipg"})


def test_the_penalty_length_is_the_cell_height_normal_to_the_edge():
    """On the 64 x 1 strip [0, 10] x [0, 1] (cells 0.156 x 1, halved by a diagonal)
    the penalty length is the height ``2|K|/|E|`` of the cell across each edge,
    not its diameter (about 1): 1 on the long sides, 0.15625 on the short ones,
    and over the interior edges ``int h_E ds`` = 63 x 0.15625 (the cross edges,
    height 0.15625 on both sides) + 64 x 2|K| (each diagonal) = 127 x 0.15625."""
    import ufl
    from fenics_fibershell.discretisation import c1
    from fenics_fibershell import compat
    sim = Simulation(variant("cantilever_roll.toml", {"geometry.cells": [64, 1]}), comm, **quiet)
    mesh, tags = sim.model.mesh, sim.model.facet_tags
    h = c1.cell_height(mesh)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=tags)
    edges = {name: compat.assemble_scalar(h * ds(tag)) for name, tag in sim.model.edges.items()}
    assert abs(edges["bottom"] - 10.0) < 1e-12 and abs(edges["top"] - 10.0) < 1e-12
    assert abs(edges["left"] - 0.15625) < 1e-14 and abs(edges["right"] - 0.15625) < 1e-14
    interior = compat.assemble_scalar(c1.edge_length(h) * ufl.dS(domain=mesh))
    assert abs(interior - 127 * 0.15625) < 1e-11


@pytest.mark.parametrize("mesh", ["uniform", "graded"])
def test_rollup_on_stretched_cells_does_not_depend_on_alpha(mesh):
    """The strip rolled into a full circle, P3, one cell across: 64 cells of aspect
    ratio 6.4, or 32 cells graded by 1.08 (aspect 12.6 at the clamp down to 1.2).
    With the cell-height penalty length the symmetric (``lagged``) error changes by
    less than a factor 2.5 over alpha 0.25x..16x (measured 1.7e-7 / 3.4e-7 uniform,
    1.5e-5 / 3.3e-5 graded); with the cell diameter the incomplete variant's error
    on 64 x 1 changed 12-fold over 0.25x..4x (docs/accuracy.md)."""
    geometry = ({"geometry.cells": [64, 1]} if mesh == "uniform" else
                {"geometry": {"mesh": "gmsh:graded_strip", "options": {"n": 32, "ratio": 1.08},
                              "edges": ["left", "right", "bottom", "top"]}})
    exact = verify.cantilever_roll_reference(variant("cantilever_roll.toml"), 1.0)["tip_u"]
    errors = []
    for factor in (0.25, 16.0):
        scene = variant("cantilever_roll.toml", {**geometry, "discretisation.penalty": factor * 72.0})
        result = Simulation(scene, comm, **quiet).run()
        assert result["status"] == "ok"
        errors.append(abs(result["outputs"]["tip_u"] - exact) / scene["parameters"]["L"])
    assert max(errors) < (5e-7 if mesh == "uniform" else 5e-5), errors
    assert max(errors) / min(errors) < 2.5, errors
