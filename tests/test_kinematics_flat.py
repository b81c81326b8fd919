"""Flat analytic configurations of the theory's Sec. "Analytical solutions".

Each quantity is evaluated at interior points of every cell and compared with
its closed form; integrals are compared with closed-form integrals.  The
displacements are exact UFL expressions, so the only error is round-off
(1e-10 relative) or, for integrals, the stated quadrature error.
"""
import math

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.discretisation import geometry
from fenics_fibershell.run import postprocess
from fenics_fibershell.theory.kinematics import Kinematics

comm = MPI.COMM_WORLD
LAM = 1.3  # homogeneous stretch F = lam I


# --- circle fibres in an expanding plane, Cartesian parametrisation (Sec. s:criticalexample)
def circle_fibres(xi):
    """Concentric circles about the origin: L ~ (-Y, X)."""
    return ufl.as_vector((-xi[1], xi[0]))


@pytest.fixture(scope="module")
def square():
    return geometry.rectangle(comm, (0.5, 0.5), (1.5, 1.5), (6, 6))


def expanding_circle_values(mesh, u_of_X=None):
    xi = ufl.SpatialCoordinate(mesh)
    X = geometry.plane(xi)
    u = (LAM - 1.0) * X if u_of_X is None else u_of_X
    kin = Kinematics(X, u, [circle_fibres(xi)])
    f = kin.fibres[0]
    return postprocess.evaluate(mesh, {
        "kappa_g": f.kappa_g, "kappa_g_Gamma": f.kappa_g_Gamma, "kappa_g_L": f.kappa_g_L,
        "kappa_p": f.kappa_p, "kappa_n": f.kappa_n, "tau_g": f.tau_g, "lam": f.lam,
        "kappa_g0": f.reference.kappa_g, "Gamma": kin.current.Gamma, "l": f.l, "c": f.c,
        "k_abs": f.curvature_change("geodesic", "absolute"),
        "k_se": f.curvature_change("geodesic", "stretch_excluded"),
        "K_nom": f.curvature_change("geodesic", "nominal"),
        "Bbar": f.reference.bbar_ab, "bbar": f.bbar_ab,
    })


def test_expanding_circle_cartesian(square, check):
    xi, v = expanding_circle_values(square)
    rho = np.hypot(xi[:, 0], xi[:, 1])
    r = LAM * rho
    check("kappa_g = 1/r", v["kappa_g"], 1 / r)
    check("kappa_g^L = 1/r", v["kappa_g_L"], 1 / r)
    check("kappa_p = 1/r", v["kappa_p"], 1 / r)
    check("kappa_g^0 = 1/R", v["kappa_g0"], 1 / rho)
    check("lambda", v["lam"], LAM)
    # Christoffel symbols vanish, so kappa_g^Gamma -- the whole of (e:kg2) -- is 0.
    check("Gamma = 0", v["Gamma"], 0.0, scale=1.0)
    check("kappa_g^Gamma = 0 (e:kg2 would give 0)", v["kappa_g_Gamma"], 0.0, scale=1.0)
    assert postprocess.global_max(comm, np.abs(v["kappa_g"] - v["kappa_g_Gamma"]) * r) > 0.99
    check("kappa_n = 0", v["kappa_n"], 0.0, scale=1.0)
    check("tau_g = 0", v["tau_g"], 0.0, scale=1.0)
    check("l = (-Y, X)/R", v["l"], np.column_stack([-xi[:, 1], xi[:, 0], 0 * rho]) / rho[:, None])
    check("c = n x l = -(X, Y)/R", v["c"], -np.column_stack([xi[:, 0], xi[:, 1], 0 * rho]) / rho[:, None])
    check("absolute change 1/r - 1/R", v["k_abs"], 1 / r - 1 / rho)
    check("stretch-excluded change 0", v["k_se"], 0.0, scale=1.0)
    check("nominal change (lam - 1)/R", v["K_nom"], (LAM - 1) / rho)
    # Bbar_ab = -sym(c0_a;b): for the Cartesian circle field, (1/R)(L (x) L) in Cartesian components.
    L = np.column_stack([-xi[:, 1], xi[:, 0]]) / rho[:, None]
    check("Bbar_ab", v["Bbar"], np.einsum("ma,mb->mab", L, L) / rho[:, None, None])
    check("bbar_ab = lam Bbar_ab", v["bbar"], LAM * v["Bbar"])


def test_expanding_circle_integral(square):
    """int kappa_g da over the current square = lam int int dX dY / |X| (closed form)."""
    xi = ufl.SpatialCoordinate(square)
    X = geometry.plane(xi)
    kin = Kinematics(X, (LAM - 1) * X, [circle_fibres(xi)])
    computed = postprocess.integral(kin.fibres[0].kappa_g, square, 10, weight=kin.current.area_ratio)

    def F(x, y):  # d2F/dxdy = 1/sqrt(x^2 + y^2)
        return x * math.asinh(y / x) + y * math.asinh(x / y)
    exact = LAM * (F(1.5, 1.5) - F(0.5, 1.5) - F(1.5, 0.5) + F(0.5, 0.5))
    # Quadrature error of degree 10 on 6x6 cells for the smooth 1/rho: measured 1e-13.
    assert abs(computed - exact) / exact < 1e-11


def test_expanding_circle_on_gmsh_annulus_with_p2_displacement(check):
    """The same state on the gmsh annulus, with u a P2 Function (exact for F = lam I)."""
    mesh, _, facet_tags, edges = geometry.from_gmsh_script("annulus", comm, inner_radius=1.0, outer_radius=2.0, h=0.3)
    assert set(edges) == {"inner", "outer"}
    assert comm.allreduce(facet_tags.values.size, op=MPI.SUM) > 0
    V = compat.vector_space(mesh, 2)
    u = compat.function(V)
    u.interpolate(lambda x: np.vstack([(LAM - 1) * x[0], (LAM - 1) * x[1], 0 * x[0]]))
    xi, v = expanding_circle_values(mesh, u)
    r = LAM * np.hypot(xi[:, 0], xi[:, 1])
    check("kappa_g = 1/r (P2 u)", v["kappa_g"], 1 / r, rtol=1e-9)
    check("kappa_g^Gamma = 0 (P2 u)", v["kappa_g_Gamma"], 0.0, rtol=1e-9, scale=1.0)


# --- annulus in the polar parametrisation (Sec. s:example_diskexpan) -----------
R_I, R_O, PHI = 1.5, 3.0, math.pi / 2


@pytest.fixture(scope="module")
def polar_values():
    mesh = geometry.rectangle(comm, (R_I, 0.0), (R_O, PHI), (5, 7))
    xi = ufl.SpatialCoordinate(mesh)
    X = geometry.polar(xi)
    kin = Kinematics(X, (LAM - 1) * X, [ufl.as_vector((0.0, 1.0))])
    f = kin.fibres[0]
    xi_pts, v = postprocess.evaluate(mesh, {
        "bbar": f.bbar_ab, "Bbar": f.reference.bbar_ab, "kappa_g": f.kappa_g,
        "kappa_g_Gamma": f.kappa_g_Gamma, "kappa_g_L": f.kappa_g_L,
        "k_g": f.curvature_change("geodesic", "stretch_excluded"),
        "K_g": f.curvature_change("geodesic", "nominal"),
        "a": kin.current.a_ab, "A": kin.reference.a_ab, "Gamma": kin.current.Gamma,
        "c_cov": f.c_cov, "l_alpha": f.l_alpha, "lam": f.lam, "J": kin.J,
    })
    area = postprocess.integral(f.kappa_g, mesh, 6, weight=kin.current.area_ratio)
    return xi_pts, v, area


def test_annulus_polar_in_plane_curvature(polar_values, check):
    xi, v, _ = polar_values
    R = xi[:, 0]
    r, zero = LAM * R, 0 * R
    diag = lambda p, q: np.stack([np.column_stack([p, zero]), np.column_stack([zero, q])], axis=1)
    check("bbar = diag(0, r)", v["bbar"], diag(zero, r))
    check("Bbar = diag(0, R)", v["Bbar"], diag(zero, R))
    check("kappa_g = 1/r", v["kappa_g"], 1 / r)
    check("k_g = kappa_g lam - kappa_g^0 = 0", v["k_g"], 0.0, scale=1.0)
    check("K_g = (lam - 1)/R != 0", v["K_g"], (LAM - 1) / R)
    assert postprocess.global_max(comm, np.abs(v["K_g"])) > 0.09
    check("a_ab = diag(lam^2, r^2)", v["a"], diag(LAM ** 2 + zero, r ** 2))
    check("A_ab = diag(1, R^2)", v["A"], diag(1 + zero, R ** 2))
    Gamma = np.zeros((R.size, 2, 2, 2))
    Gamma[:, 0, 1, 1] = -R                # Gamma^1_22 = -R (unchanged by F = lam I)
    Gamma[:, 1, 0, 1] = Gamma[:, 1, 1, 0] = 1 / R
    check("Gamma (polar)", v["Gamma"], Gamma)
    # In polar coordinates S = Gamma - Gamma_0 = 0: kappa_g^Gamma vanishes, kappa_g^L carries 1/r.
    check("kappa_g^Gamma = 0", v["kappa_g_Gamma"], 0.0, scale=1.0)
    check("kappa_g^L = 1/r", v["kappa_g_L"], 1 / r)
    check("c_alpha = (-lam, 0)", v["c_cov"], np.column_stack([-LAM + zero, zero]))
    check("l^alpha = (0, 1/r)", v["l_alpha"], np.column_stack([zero, 1 / r]))
    check("J = lam^2", v["J"], LAM ** 2)


def test_annulus_polar_integral(polar_values):
    """int kappa_g da = int int (1/r) lam^2 R dR dphi = lam PHI (R_o - R_i)."""
    _, _, computed = polar_values
    exact = LAM * PHI * (R_O - R_I)
    assert abs(computed - exact) / exact < 1e-12   # the integrand is a constant times R / R


# --- biaxial stretch with diagonal fibres (e:eg4_metric)-(e:eg4_LamGamm) -------
def test_biaxial_invariants(check):
    L0, H0, lam_l, lam_h = 2.0, 1.0, 1.25, 0.9
    mesh = geometry.rectangle(comm, (0.0, 0.0), (1.0, 1.0), (3, 3))
    xi = ufl.SpatialCoordinate(mesh)
    X = ufl.as_vector((L0 * xi[0], H0 * xi[1], 0.0))            # A_1 = L e_1, A_2 = H e_2
    u = ufl.as_vector(((lam_l - 1) * L0 * xi[0], (lam_h - 1) * H0 * xi[1], 0.0))
    kin = Kinematics(X, u, [ufl.as_vector((1.0, 1.0)), ufl.as_vector((1.0, -1.0))])
    _, v = postprocess.evaluate(mesh, {
        "I1": kin.I1, "J": kin.J, "L1": kin.fibres[0].Lambda, "L2": kin.fibres[1].Lambda,
        "g12": kin.gamma(0, 1), "g0": kin.gamma0(0, 1), "gh": kin.gamma_hat(0, 1),
        "L_alpha": kin.fibres[0].L_alpha,
    })
    l, h, D2 = lam_l * L0, lam_h * H0, L0 ** 2 + H0 ** 2
    check("I1 = lam_l^2 + lam_h^2", v["I1"], lam_l ** 2 + lam_h ** 2)
    check("J = lam_l lam_h", v["J"], lam_l * lam_h)
    check("Lambda_1 = (l^2 + h^2)/D^2", v["L1"], (l ** 2 + h ** 2) / D2)
    check("Lambda_2 = (l^2 + h^2)/D^2", v["L2"], (l ** 2 + h ** 2) / D2)
    check("gamma_12 = (l^2 - h^2)/D^2", v["g12"], (l ** 2 - h ** 2) / D2)
    check("gamma^0_12 = (L^2 - H^2)/D^2", v["g0"], (L0 ** 2 - H0 ** 2) / D2)
    check("hat gamma_12 = gamma_12 / Lambda", v["gh"], (l ** 2 - h ** 2) / (l ** 2 + h ** 2))
    check("L^alpha = (1, 1)/D", v["L_alpha"], np.full((v["L_alpha"].shape[0], 2), 1 / math.sqrt(D2)))


# --- picture frame (e:Lab_eg4_solpic)-(e:ex4_stress_picf) ----------------------
@pytest.mark.parametrize("theta_deg", [0.0, 25.0, 60.0])
def test_picture_frame_invariants(theta_deg, check):
    L0, phi0 = 1.7, math.pi / 4
    phi = 0.5 * (math.radians(theta_deg) + math.pi / 2)         # theta = 2 phi - 90 deg
    mesh = geometry.rectangle(comm, (0.0, 0.0), (1.0, 1.0), (3, 3))
    xi = ufl.SpatialCoordinate(mesh)

    def frame(p):  # a_1 = L0 (cos p, sin p), a_2 = L0 (-cos p, sin p)
        return ufl.as_vector((L0 * math.cos(p) * (xi[0] - xi[1]), L0 * math.sin(p) * (xi[0] + xi[1]), 0.0))
    X = frame(phi0)
    kin = Kinematics(X, frame(phi) - X, [ufl.as_vector((1.0, 0.0)), ufl.as_vector((0.0, 1.0))])
    _, v = postprocess.evaluate(mesh, {
        "I1": kin.I1, "J": kin.J, "C": kin.C, "L1": kin.fibres[0].Lambda, "L2": kin.fibres[1].Lambda,
        "g12": kin.gamma(0, 1), "g0": kin.gamma0(0, 1), "shear": kin.shear_angle(0, 1),
    })
    c2 = math.cos(2 * phi)
    check("C^a_b", v["C"], np.array([[1.0, -c2], [-c2, 1.0]]))
    check("J = sin 2 phi", v["J"], math.sin(2 * phi))
    check("I1 = 2", v["I1"], 2.0)
    check("Lambda_1 = 1", v["L1"], 1.0)
    check("Lambda_2 = 1", v["L2"], 1.0)
    check("gamma_12 = -cos 2 phi", v["g12"], -c2, scale=1.0)
    check("gamma^0_12 = 0", v["g0"], 0.0, scale=1.0)
    check("shear angle theta", v["shear"], math.radians(theta_deg), scale=1.0)
