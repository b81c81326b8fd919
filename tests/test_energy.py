"""Closed-form double forces P = dW/dx_,ab of the bending terms against UFL's
derivative, for every mode and measure, on a curved, non-trivially deformed shell."""
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fenics_fibershell import energy, geometry, postprocess
from fenics_fibershell.kinematics import MEASURES, MODES, Kinematics

comm = MPI.COMM_WORLD


@pytest.fixture(scope="module")
def setting():
    mesh = geometry.rectangle(comm, (-1.0, 0.0), (1.0, 1.5), (2, 2))
    xi = ufl.SpatialCoordinate(mesh)
    X = geometry.cylinder(2.0)(xi)
    u = ufl.as_vector((0.1 * ufl.sin(xi[0]) * xi[1], 0.05 * ufl.cos(2 * xi[1]) + 0.03 * xi[0] ** 2,
                       0.1 * xi[0] * xi[1] ** 2))
    direction = ufl.as_vector((ufl.cos(0.3 + 0.4 * xi[0]), ufl.sin(0.3 + 0.4 * xi[0])))
    return mesh, Kinematics(X, u, [direction], hessian_variable=True)


@pytest.mark.parametrize("measure", MEASURES)
@pytest.mark.parametrize("mode", MODES)
def test_closed_form_double_force(setting, check, mode, measure):
    mesh, kin = setting
    effect = energy.fibre_bending(kin.fibres[0], mode, 1.3, measure, "f")
    _, v = postprocess.evaluate(mesh, {"P": effect.P, "dW/dG": ufl.diff(effect.W, kin.G)})
    sym = lambda P: 0.5 * (P + P.transpose(0, 1, 3, 2))      # only sym(P) meets nu (x) nu
    check(f"P ({mode}, {measure})", sym(v["P"]), sym(v["dW/dG"]), rtol=1e-12)
    assert postprocess.global_max(comm, np.abs(v["P"])) > 1e-3
