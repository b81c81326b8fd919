"""Curved configurations: pure bending (Sec. "Pure bending"), a curved reference
surface with curved fibres against finite differences of the embedding in NumPy,
invariance under superimposed rigid motions, and the identities of Sec. 2."""
import math

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fenics_fibershell.discretisation import geometry
from fenics_fibershell.theory import kinematics
from fenics_fibershell.run import postprocess
from fenics_fibershell.theory.kinematics import Kinematics

comm = MPI.COMM_WORLD


# --- pure bending of a flat sheet into a cylinder (e:pureMA)-(e:babEx) -------
KAPPA, LAM_L, LAM_S, THETA0 = 0.8, 1.1, 0.95, math.radians(30.0)


@pytest.fixture(scope="module")
def bending():
    mesh = geometry.rectangle(comm, (0.0, 0.0), (2.0, 1.0), (6, 3))
    xi = ufl.SpatialCoordinate(mesh)
    X = geometry.plane(xi)
    th, r = KAPPA * LAM_L * xi[0], 1.0 / KAPPA
    x = ufl.as_vector((r * ufl.sin(th), LAM_S * xi[1], r * (1 - ufl.cos(th))))
    kin = Kinematics(X, x - X, [ufl.as_vector((1.0, 0.0)),
                                ufl.as_vector((math.cos(THETA0), math.sin(THETA0)))])
    f, g = kin.fibres
    xi_pts, v = postprocess.evaluate(mesh, {
        "a": kin.current.a_ab, "b": kin.current.b_ab, "b_mixed": kin.current.b_mixed,
        "H": kin.current.H, "kappa": kin.current.kappa, "n": kin.current.n, "J": kin.J, "I1": kin.I1,
        "K_ab": kin.K_ab,
        **{f"{name}_{k}": e for k, fib in enumerate((f, g)) for name, e in {
            "kn": fib.kappa_n, "tg": fib.tau_g, "kg": fib.kappa_g, "kp": fib.kappa_p, "lam": fib.lam,
            "kn_abs": fib.curvature_change("normal", "absolute"),
            "kn_se": fib.curvature_change("normal", "stretch_excluded"),
            "Kn": fib.curvature_change("normal", "nominal"),
            "tg_abs": fib.curvature_change("torsion", "absolute"),
            "tg_se": fib.curvature_change("torsion", "stretch_excluded"),
            "Tg": fib.curvature_change("torsion", "nominal"),
            "kg_abs": fib.curvature_change("geodesic", "absolute")}.items()},
    })
    H_int = postprocess.integral(kin.current.H, mesh, 6, weight=kin.current.area_ratio)
    return xi_pts, v, H_int


def test_pure_bending_surface(bending, check):
    xi, v, _ = bending
    m = xi.shape[0]
    diag = lambda p, q: np.broadcast_to(np.array([[p, 0.0], [0.0, q]]), (m, 2, 2))
    check("a_ab = diag(lam_l^2, lam_s^2)", v["a"], diag(LAM_L ** 2, LAM_S ** 2))
    check("b_ab = diag(kappa lam_l^2, 0)", v["b"], diag(KAPPA * LAM_L ** 2, 0.0))
    check("b^a_b = diag(kappa, 0)", v["b_mixed"], diag(KAPPA, 0.0))
    check("K_ab = b_ab (flat reference)", v["K_ab"], diag(KAPPA * LAM_L ** 2, 0.0))
    check("H = kappa/2", v["H"], KAPPA / 2)
    check("Gaussian curvature 0", v["kappa"], 0.0, scale=1.0)
    th = KAPPA * LAM_L * xi[:, 0]
    check("n = (-sin, 0, cos)", v["n"], np.column_stack([-np.sin(th), 0 * th, np.cos(th)]))
    check("J = lam_l lam_s", v["J"], LAM_L * LAM_S)
    check("I1", v["I1"], LAM_L ** 2 + LAM_S ** 2)


def test_pure_bending_fibre_along_bending_direction(bending, check):
    _, v, _ = bending
    check("kappa_n = kappa", v["kn_0"], KAPPA)
    check("K_n = kappa lam_l^2", v["Kn_0"], KAPPA * LAM_L ** 2)
    check("k_n = kappa lam_l", v["kn_se_0"], KAPPA * LAM_L)
    check("absolute k_n = kappa", v["kn_abs_0"], KAPPA)
    check("tau_g = 0", v["tg_0"], 0.0, scale=1.0)
    check("kappa_g = 0", v["kg_0"], 0.0, scale=1.0)
    check("kappa_p = kappa", v["kp_0"], KAPPA)


def test_pure_bending_oblique_fibre_is_a_helix(bending, check):
    """A fibre at THETA0 becomes a helix: Euler's formula kappa_n = kappa cos^2 psi,
    tau_g = -kappa sin psi cos psi, kappa_g = 0, with psi its current angle."""
    _, v, _ = bending
    lam = math.hypot(LAM_L * math.cos(THETA0), LAM_S * math.sin(THETA0))
    cpsi, spsi = LAM_L * math.cos(THETA0) / lam, LAM_S * math.sin(THETA0) / lam
    check("lambda", v["lam_1"], lam)
    check("kappa_n (Euler)", v["kn_1"], KAPPA * cpsi ** 2)
    check("tau_g", v["tg_1"], -KAPPA * spsi * cpsi)
    check("kappa_g = 0 (helix is a geodesic)", v["kg_1"], 0.0, scale=1.0)
    check("kappa_p = |kappa_n|", v["kp_1"], KAPPA * cpsi ** 2)
    check("K_n = kappa_n lam^2", v["Kn_1"], KAPPA * cpsi ** 2 * lam ** 2)
    check("t_g = tau_g lam", v["tg_se_1"], -KAPPA * spsi * cpsi * lam)
    check("absolute t_g", v["tg_abs_1"], -KAPPA * spsi * cpsi)
    # T_g = b_ab c0^a L^b with c0 = (-sin, cos), L = (cos, sin) (Table 1).
    check("T_g", v["Tg_1"], KAPPA * LAM_L ** 2 * (-math.sin(THETA0)) * math.cos(THETA0))


def test_pure_bending_mean_curvature_integral(bending):
    _, _, H_int = bending
    exact = KAPPA / 2 * LAM_L * LAM_S * 2.0 * 1.0
    assert abs(H_int - exact) / exact < 1e-12


# --- curved reference (cylinder) with curved fibres vs NumPy finite differences
RADIUS = 2.0


def fibre_angle(x1, x2, m=np):
    return 0.3 + 0.4 * x1 + 0.2 * m.sin(2.0 * x2)


def displacement(x1, x2, m=np):
    return (0.1 * m.sin(x1) * x2, 0.05 * m.cos(2.0 * x2) + 0.03 * x1 * x1, 0.1 * x1 * x2 * x2)


def cylinder_np(x1, x2):
    t = x1 / RADIUS
    return np.stack([RADIUS * np.sin(t), x2, RADIUS * np.cos(t)], axis=-1)


class FD:
    """Independent NumPy kinematics: central differences of the embedding and of
    the fibre fields, definitions only (e:bab), (e:binplane2), (e:kgdefinitionnew)."""
    h = 1e-3

    def __init__(self, x_of, direction_of, X_of):
        self.x_of, self.direction_of, self.X_of = x_of, direction_of, X_of

    def d(self, f, xi, alpha):
        """4th-order central difference of f (array-valued) along xi^alpha."""
        e = np.zeros(2)
        e[alpha] = self.h
        return (-f(xi + 2 * e) + 8 * f(xi + e) - 8 * f(xi - e) + f(xi - 2 * e)) / (12 * self.h)

    def tangents(self, xi, of=None):
        of = of or self.x_of
        return np.stack([self.d(of, xi, 0), self.d(of, xi, 1)], axis=-1)   # (m, 3, 2)

    def normal(self, xi, of=None):
        a = self.tangents(xi, of)
        nn = np.cross(a[..., 0], a[..., 1])
        return nn / np.linalg.norm(nn, axis=-1, keepdims=True)

    def L(self, xi):
        """Unit reference fibre vector L = L^alpha A_alpha."""
        A = self.tangents(xi, self.X_of)
        Lv = np.einsum("mia,ma->mi", A, self.direction_of(xi))
        return Lv / np.linalg.norm(Lv, axis=-1, keepdims=True)

    def l(self, xi, of=None):
        """Current unit fibre vector l = F L / |F L|, F L = L^alpha a_alpha."""
        of = of or self.x_of
        A = self.tangents(xi, self.X_of)
        Linv = np.einsum("mia,mi->ma", np.linalg.pinv(A).transpose(0, 2, 1), self.L(xi))  # L^alpha
        FL = np.einsum("mia,ma->mi", self.tangents(xi, of), Linv)
        return FL / np.linalg.norm(FL, axis=-1, keepdims=True)

    def c(self, xi, of=None):
        return np.cross(self.normal(xi, of), self.l(xi, of))

    def quantities(self, xi, of=None):
        of = of or self.x_of
        a = self.tangents(xi, of)
        a_ab = np.einsum("mia,mib->mab", a, a)
        a_con = np.einsum("mia,mab->mib", a, np.linalg.inv(a_ab))
        n, l, c = self.normal(xi, of), self.l(xi, of), self.c(xi, of)
        dn = np.stack([self.d(lambda s: self.normal(s, of), xi, k) for k in range(2)], axis=-1)
        b = -np.einsum("mia,mib->mab", dn, a)                                   # (e:bab)
        dc = np.stack([self.d(lambda s: self.c(s, of), xi, k) for k in range(2)], axis=-1)
        ca_b = np.einsum("mia,mib->mab", dc, a)
        bbar = -0.5 * (ca_b + ca_b.transpose(0, 2, 1))                          # (e:binplane2)
        dl = np.stack([self.d(lambda s: self.l(s, of), xi, k) for k in range(2)], axis=-1)
        l_alpha = np.einsum("mia,mi->ma", a_con, l)
        l_s = np.einsum("mia,ma->mi", dl, l_alpha)                              # (e:ells2)
        dA = np.stack([self.d(lambda s: self.tangents(s, of), xi, k) for k in range(2)], axis=-1)
        Gamma = np.einsum("mig,miab->mgab", a_con, dA)                          # (e:Gamaab)
        A = self.tangents(xi, self.X_of)
        A_ab = np.einsum("mia,mib->mab", A, A)
        A_con = np.einsum("mia,mab->mib", A, np.linalg.inv(A_ab))
        dL = np.stack([self.d(self.L, xi, k) for k in range(2)], axis=-1)
        L_semi = np.einsum("mia,mib->mab", A_con, dL)                           # L^a_;b = A^a . L_,b
        Lvec = self.L(xi)
        L_alpha = np.einsum("mia,mi->ma", A_con, Lvec)
        lam = np.linalg.norm(np.einsum("mia,ma->mi", a, L_alpha), axis=-1)
        c_cov = np.einsum("mia,mi->ma", a, c)
        b_mixed = np.einsum("mag,mgb->mab", np.linalg.inv(a_ab), b)
        return {
            "a_ab": a_ab, "b_ab": b, "bbar_ab": bbar, "Gamma": Gamma, "n": n, "l": l, "c": c, "lam": lam,
            "H": 0.5 * np.trace(b_mixed, axis1=1, axis2=2), "kappa": np.linalg.det(b_mixed),
            "kappa_n": np.einsum("mi,mi->m", n, l_s), "kappa_g": np.einsum("mi,mi->m", c, l_s),
            "tau_g": -np.einsum("mia,ma,mi->m", dn, l_alpha, c), "kappa_p": np.linalg.norm(l_s, axis=-1),
            "kappa_g_L": np.einsum("ma,mab,mb->m", c_cov, L_semi, l_alpha) / lam,
            "c_semicolon": ca_b,  # [c_b;a] = a_b . c_,a, row a
            "J": np.sqrt(np.linalg.det(a_ab) / np.linalg.det(A_ab)),
            "I1": np.einsum("mab,mab->m", np.linalg.inv(A_ab), a_ab),
        }


def curved_setup(mesh, rotation=None, shift=None):
    xi = ufl.SpatialCoordinate(mesh)
    X = geometry.cylinder(RADIUS)(xi)
    x = X + ufl.as_vector(displacement(xi[0], xi[1], ufl))
    if rotation is not None:
        x = ufl.as_matrix(rotation.tolist()) * x + ufl.as_vector(shift.tolist())
    th = fibre_angle(xi[0], xi[1], ufl)
    second = kinematics.direction_at_angle(kinematics.Surface(X), th + math.pi / 3)
    return Kinematics(X, x - X, [ufl.as_vector((ufl.cos(th), ufl.sin(th))), second])


def fd_model():
    def x_of(s):
        u = np.stack(displacement(s[..., 0], s[..., 1]), axis=-1)
        return cylinder_np(s[..., 0], s[..., 1]) + u

    def direction_of(s):   # the cylinder is arc-length parametrised: A_ab = I
        th = fibre_angle(s[..., 0], s[..., 1])
        return np.stack([np.cos(th), np.sin(th)], axis=-1)
    return FD(x_of, direction_of, lambda s: cylinder_np(s[..., 0], s[..., 1]))


@pytest.fixture(scope="module")
def curved_mesh():
    return geometry.rectangle(comm, (-1.0, 0.0), (1.0, 1.5), (4, 3))


def fem_quantities(kin, k=0):
    f = kin.fibres[k]
    return {"a_ab": kin.current.a_ab, "b_ab": kin.current.b_ab, "bbar_ab": f.bbar_ab,
            "Gamma": kin.current.Gamma, "n": kin.current.n, "l": f.l, "c": f.c, "lam": f.lam,
            "H": kin.current.H, "kappa": kin.current.kappa, "kappa_n": f.kappa_n, "kappa_g": f.kappa_g,
            "tau_g": f.tau_g, "kappa_p": f.kappa_p, "kappa_g_L": f.kappa_g_L,
            "c_semicolon": f.c_semicolon, "J": kin.J, "I1": kin.I1}


# The nested 4th-order differences (h = 1e-3) carry a round-off of ~1e-9 relative.
FD_RTOL = 2e-8


def test_curved_reference_against_finite_differences(curved_mesh, check):
    xi, v = postprocess.evaluate(curved_mesh, fem_quantities(curved_setup(curved_mesh)))
    ref = fd_model().quantities(xi)
    for name, expected in ref.items():
        check(f"{name} vs finite differences", v[name], expected, rtol=FD_RTOL)
    # (e:binplane) with the covariant derivative of c taken from the differences alone
    c_semi = ref["c_semicolon"]
    check("bbar_ab = -sym(c_a;b) (e:binplane)", v["bbar_ab"], -0.5 * (c_semi + c_semi.transpose(0, 2, 1)),
          rtol=FD_RTOL)
    # The reference configuration of the same fibre: Bbar, kappa_g^0, c0.
    fd = fd_model()
    ref0 = FD(fd.X_of, fd.direction_of, fd.X_of).quantities(xi)
    f0 = curved_setup(curved_mesh).fibres[0].reference
    _, v0 = postprocess.evaluate(curved_mesh, {"Bbar": f0.bbar_ab, "kg0": f0.kappa_g, "c0": f0.c,
                                               "kn0": f0.kappa_n, "tg0": f0.tau_g})
    check("Bbar_ab vs finite differences", v0["Bbar"], ref0["bbar_ab"], rtol=FD_RTOL)
    check("kappa_g^0 vs finite differences", v0["kg0"], ref0["kappa_g"], rtol=FD_RTOL)
    check("kappa_n^0 = -cos^2/R", v0["kn0"], ref0["kappa_n"], rtol=FD_RTOL)
    check("tau_g^0", v0["tg0"], ref0["tau_g"], rtol=FD_RTOL)
    check("c_0", v0["c0"], ref0["c"], rtol=FD_RTOL)


def test_curved_reference_closed_forms(curved_mesh, check):
    """On the undeformed cylinder: kappa_n^0 = -cos^2(theta)/R and tau_g^0 = sin cos / R
    (B = -A_1 (x) A_1 / R), H = -1/(2R), kappa = 0."""
    xi = ufl.SpatialCoordinate(curved_mesh)
    X = geometry.cylinder(RADIUS)(xi)
    th = fibre_angle(xi[0], xi[1], ufl)
    kin = Kinematics(X, ufl.as_vector((0.0, 0.0, 0.0)), [ufl.as_vector((ufl.cos(th), ufl.sin(th)))])
    f = kin.fibres[0]
    pts, v = postprocess.evaluate(curved_mesh, {"kn": f.kappa_n, "tg": f.tau_g, "H": kin.current.H,
                                                "kappa": kin.current.kappa, "lam": f.lam})
    t = fibre_angle(pts[:, 0], pts[:, 1])
    check("kappa_n^0", v["kn"], -np.cos(t) ** 2 / RADIUS)
    check("tau_g^0", v["tg"], np.sin(t) * np.cos(t) / RADIUS)
    check("H^0", v["H"], -0.5 / RADIUS)
    check("kappa^0", v["kappa"], 0.0, scale=1.0)
    check("lambda = 1", v["lam"], 1.0)


def random_rigid_motion(seed):
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q, rng.normal(size=3)


def invariants(kin):
    out = {"a_ab": kin.current.a_ab, "b_ab": kin.current.b_ab, "H": kin.current.H,
           "kappa": kin.current.kappa, "I1": kin.I1, "J": kin.J, "gamma_12": kin.gamma(0, 1),
           "gamma_hat_12": kin.gamma_hat(0, 1), "Gamma": kin.current.Gamma}
    for k, f in enumerate(kin.fibres):
        out.update({f"bbar_{k}": f.bbar_ab, f"kappa_n_{k}": f.kappa_n, f"kappa_g_{k}": f.kappa_g,
                    f"kappa_g_Gamma_{k}": f.kappa_g_Gamma, f"kappa_g_L_{k}": f.kappa_g_L,
                    f"tau_g_{k}": f.tau_g, f"kappa_p_{k}": f.kappa_p, f"Lambda_{k}": f.Lambda})
        for mode in kinematics.MODES:
            for measure in kinematics.MEASURES:
                out[f"{mode}_{measure}_{k}"] = f.curvature_change(mode, measure)
    return out


@pytest.mark.parametrize("seed", [1, 2])
def test_invariance_under_rigid_motions(curved_mesh, seed, check):
    Q, t = random_rigid_motion(seed)
    _, base = postprocess.evaluate(curved_mesh, invariants(curved_setup(curved_mesh)))
    _, moved = postprocess.evaluate(curved_mesh, invariants(curved_setup(curved_mesh, Q, t)))
    for name in base:
        check(f"{name} after a rigid motion", moved[name], base[name], rtol=1e-10)


def test_identities(curved_mesh, check):
    kin = curved_setup(curved_mesh)
    f = kin.fibres[1]
    xi, v = postprocess.evaluate(curved_mesh, {
        "kp": f.kappa_p, "kg": f.kappa_g, "kn": f.kappa_n, "l.c": ufl.dot(f.l, f.c),
        "|c|": ufl.sqrt(ufl.dot(f.c, f.c)), "|l|": ufl.sqrt(ufl.dot(f.l, f.l)), "c.n": ufl.dot(f.c, kin.current.n),
        "kgG": f.kappa_g_Gamma, "kgL": f.kappa_g_L, "kg_def": ufl.dot(f.c, f.curvature_vector),
        "bbar": f.bbar_ab, "c_semi": f.c_semicolon, "L_alpha": f.L_alpha,
    })
    th = fibre_angle(xi[:, 0], xi[:, 1]) + math.pi / 3
    check("direction_at_angle on the cylinder", v["L_alpha"], np.column_stack([np.cos(th), np.sin(th)]))
    check("kappa_p^2 = kappa_g^2 + kappa_n^2", v["kp"] ** 2, v["kg"] ** 2 + v["kn"] ** 2)
    check("l . c = 0", v["l.c"], 0.0, scale=1.0)
    check("|c| = 1", v["|c|"], 1.0)
    check("|l| = 1", v["|l|"], 1.0)
    check("c . n = 0", v["c.n"], 0.0, scale=1.0)
    check("kappa_g = kappa_g^Gamma + kappa_g^L (e:kgok)", v["kg"], v["kgG"] + v["kgL"])
    check("kappa_g = c . l_,s (e:kgdefinitionnew)", v["kg"], v["kg_def"])
    assert postprocess.global_max(comm, np.abs(v["kgG"])) > 1e-2 and postprocess.global_max(comm, np.abs(v["kgL"])) > 1e-2


def test_a_broken_term_is_detected(curved_mesh, monkeypatch):
    """Mutation check: dropping the symmetrisation of (e:bbarab_ok) leaves kappa_g
    intact but must fail the comparison of bbar_ab with the finite differences."""
    monkeypatch.setattr(kinematics, "sym", lambda A: A)
    xi, v = postprocess.evaluate(curved_mesh, {"bbar_ab": curved_setup(curved_mesh).fibres[0].bbar_ab})
    from conftest import max_rel_error
    assert max_rel_error(v["bbar_ab"], fd_model().quantities(xi)["bbar_ab"]) > 100 * FD_RTOL


def test_sphere_map_has_the_sphere_metric_and_curvature(check):
    """geometry.sphere(R), xi = (phi, theta): A_ab = R^2 diag(cos^2 theta, 1),
    B_ab = -R diag(cos^2 theta, 1) with the outward normal N = X/R, so
    H = -1/R and the Gaussian curvature 1/R^2."""
    R = 2.5
    mesh = geometry.rectangle(comm, (0.0, -0.6), (1.0, 0.6), (3, 4))
    xi_ufl = ufl.SpatialCoordinate(mesh)
    X = geometry.sphere(R)(xi_ufl)
    surface = kinematics.Surface(X)
    xi, v = postprocess.evaluate(mesh, {"A": surface.a_ab, "B": surface.b_ab, "N": surface.n, "X": X,
                                        "H": surface.H, "K": surface.kappa})
    c2 = np.cos(xi[:, 1]) ** 2
    zero = np.zeros_like(c2)
    check("A_ab", v["A"], R ** 2 * np.stack([np.stack([c2, zero], -1), np.stack([zero, 1 + zero], -1)], -2))
    check("B_ab", v["B"], -R * np.stack([np.stack([c2, zero], -1), np.stack([zero, 1 + zero], -1)], -2))
    check("N = X / R", v["N"], v["X"] / R)
    check("H = -1/R", v["H"], -1 / R)
    check("kappa = 1/R^2", v["K"], 1 / R ** 2)
