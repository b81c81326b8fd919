"""The interior-penalty variants (``c1.VARIANTS``): the symmetric one is what it
claims, and it gains the duality order (docs/accuracy.md, "Interior-penalty variants")."""
import math

import pytest
from mpi4py import MPI
from petsc4py import PETSc

from fenics_fibershell import solver, verify
from fenics_fibershell.scene import SceneError
from fenics_fibershell.simulation import Simulation
from scenes import variant

comm = MPI.COMM_WORLD
quiet = {"log": lambda m: None}


def tangent_asymmetry(interior_penalty) -> float:
    """``|K - K^T| / |K|`` (Frobenius) of the Scordelis-Lo roof's tangent at the
    reference state, P3 on 4 x 4 cells."""
    sim = Simulation(variant("scordelis_lo.toml", {"discretisation.degree": 3, "geometry.cells": [4, 4],
                                                   "discretisation.interior_penalty": interior_penalty}),
                     comm, **quiet)
    p = sim.problem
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
