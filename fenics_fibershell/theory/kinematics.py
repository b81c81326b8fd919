"""Kinematics of a Kirchhoff–Love shell with embedded fibre families.

Every quantity of Sec. 2 and Tables 1–2 of the theory
(``shared/theory/inplane-bending-shell-theory.tex``) as a UFL expression, in
the paper's notation.  Equation labels are cited as ``(e:label)``.

Setting.  The mid-surface is described over a 2D *parameter* mesh with
coordinates ``xi = (xi^1, xi^2)`` (DOLFINx 0.5.2 cannot take Hessians on
manifold meshes).  The reference surface is a map ``X(xi)`` into R^3, the
current one is ``x = X + u``.  Derivatives ``grad`` are parametric: for a
vector ``v`` of R^3, ``grad(v)[i, alpha] = v_i,alpha``.

Array conventions (all components are parametric):

* 3-vectors: shape ``(3,)``;
* ``a_cov[:, alpha] = a_alpha`` and ``a_con[:, alpha] = a^alpha``: shape ``(3, 2)``;
* surface tensors ``t_ab`` or ``t^ab``: shape ``(2, 2)``;
* Christoffel symbols ``Gamma[gamma, alpha, beta] = Gamma^gamma_alpha beta``.

Sign conventions.  ``n = a_1 x a_2 / |a_1 x a_2|`` (e:normalmsl) and
``c = n x l`` (e:vectorcdef); the signs of ``b_ab``, ``H``, ``kappa_n``,
``tau_g``, ``bbar_ab`` and ``kappa_g`` follow from these choices (Table 1
caption).  Lengths are in the units of ``X``; curvatures in 1/length.
"""
from __future__ import annotations

from functools import cached_property

import ufl
from ufl import as_tensor, as_vector, cross, det, dot, grad, inner, inv, sqrt, sym

i, = ufl.indices(1)
al, be, ga, de = ufl.indices(4)

MEASURES = ("absolute", "stretch_excluded", "nominal")
MODES = ("normal", "geodesic", "torsion")


class Surface:
    """Geometry of one configuration ``x(xi)`` of the mid-surface.

    ``x`` is a UFL 3-vector expression of the parameter coordinates that is
    twice differentiable on each cell (``X(xi) + u`` with ``u`` of degree
    >= 2, or an analytic expression).  ``hessian`` may pass ``x_,ab`` in as a
    ``ufl.variable`` so that energies can be differentiated with respect to
    it (the C0 interior penalty needs ``dW/dx_,ab``).
    """

    def __init__(self, x, hessian=None):
        self.x = x
        self.a_cov = grad(x)                                   # a_alpha = x_,alpha (e:tangentsl)
        self.a_ab = self.a_cov.T * self.a_cov                  # a_ab = a_a . a_b (e:a_ab)
        self.a_AB = inv(self.a_ab)                             # a^ab (e:a_ab)
        self.a_con = self.a_cov * self.a_AB                    # a^alpha = a^ab a_b (e:def_dualvector)
        normal = cross(self.a_cov[:, 0], self.a_cov[:, 1])
        self.n = normal / sqrt(dot(normal, normal))            # (e:normalmsl)
        self.da = grad(grad(x)) if hessian is None else hessian  # a_alpha,beta = x_,alpha beta (e:curvector)
        self.b_ab = as_tensor(self.n[i] * self.da[i, al, be], (al, be))            # (e:bab2)
        self.Gamma = as_tensor(self.a_con[i, ga] * self.da[i, al, be], (ga, al, be))  # (e:Gamaab)

    @property
    def b_mixed(self):
        """Mixed components ``b^alpha_beta = a^alpha gamma b_gamma beta``."""
        return self.a_AB * self.b_ab

    @property
    def H(self):
        """Mean curvature ``H = b^alpha_alpha / 2`` (Table 1)."""
        return 0.5 * inner(self.a_AB, self.b_ab)

    @property
    def kappa(self):
        """Gaussian curvature ``kappa = det[b^alpha_beta]`` (Table 1)."""
        return det(self.b_ab) / det(self.a_ab)

    @property
    def area_ratio(self):
        """``sqrt(det a_ab)``: area element per unit parameter area."""
        return sqrt(det(self.a_ab))


def direction_at_angle(reference: Surface, theta):
    """Contravariant components ``L^alpha`` of the unit reference vector at
    angle ``theta`` (radians, counter-clockwise about ``N``) from ``A_1``.

    ``theta`` may be a number or a UFL expression of ``xi``.
    """
    A1 = reference.a_cov[:, 0]
    e1 = A1 / sqrt(dot(A1, A1))
    L = ufl.cos(theta) * e1 + ufl.sin(theta) * cross(reference.n, e1)
    return reference.a_con.T * L                               # L^alpha = L . A^alpha


class Fibre:
    """One fibre family embedded in ``surface``, given its reference direction.

    ``direction`` holds contravariant components ``D^alpha`` (with respect to
    ``A_alpha``) of the reference fibre direction, as numbers or UFL
    expressions of ``xi``; they need not be normalised: ``L^alpha =
    D^alpha / |D|_A``.  ``surface`` is the configuration the fibre lives on and
    ``reference`` the reference surface (pass the reference twice for the
    reference fibre ``C_0``).
    """

    def __init__(self, surface: Surface, reference: Surface, direction):
        self.surface, self.ref_surface = surface, reference
        S, R = surface, reference
        D = as_vector(direction) if isinstance(direction, (list, tuple)) else direction
        self.L_alpha = D / sqrt(dot(D, R.a_ab * D))            # L^alpha, |L| = 1
        self.L = R.a_cov * self.L_alpha                        # L = L^alpha A_alpha
        self.Lambda = dot(self.L_alpha, S.a_ab * self.L_alpha)  # Lambda = a_ab L^ab (Table 2)
        self.lam = sqrt(self.Lambda)                           # lambda l = F L (e:bellhatF)
        self.l_alpha = self.L_alpha / self.lam                 # l^alpha = L^alpha / lambda (e:bellF)
        self.l = S.a_cov * self.l_alpha                        # l = l^alpha a_alpha (e:belldef)
        self.l_cov = S.a_ab * self.l_alpha                     # l_alpha
        self.c = cross(S.n, self.l)                            # c = n x l (e:vectorcdef)
        self.c_cov = S.a_cov.T * self.c                        # c_alpha = c . a_alpha
        self.c_alpha = S.a_con.T * self.c                      # c^alpha = c . a^alpha
        self.Gamma_c = as_tensor(self.c[i] * S.da[i, al, be], (al, be))   # (e:Gama_c_and_ell)
        self.dL_alpha = grad(self.L_alpha)                     # L^alpha_,beta
        self.Lhat_up = self.dL_alpha / self.lam                # hat L^alpha_,beta (e:Lhatdefine)
        self.Lhat_down = S.a_ab * self.Lhat_up                 # hat L_alpha,beta (e:Lhatdefine)
        # w_beta = l^gamma Gamma^c_gamma beta + c^gamma hat L_gamma,beta, so that
        # c_beta;alpha = -l_beta w_alpha (e:coderivbcDef) and bbar = sym(l (x) w).
        w = as_vector(self.l_alpha[ga] * self.Gamma_c[ga, be] + self.c_alpha[ga] * self.Lhat_down[ga, be], be)
        self.c_semicolon = -ufl.outer(self.l_cov, w).T         # [c_beta;alpha]: row alpha, column beta
        self.bbar_ab = sym(ufl.outer(self.l_cov, w))           # (e:bbarab_ok)

    # -- fibre curvatures (Table 1) -------------------------------------------
    @property
    def kappa_n(self):
        """Normal curvature ``kappa_n = b_ab l^a l^b`` (e:Kn_bab)."""
        return dot(self.l_alpha, self.surface.b_ab * self.l_alpha)

    @property
    def tau_g(self):
        """Geodesic torsion ``tau_g = b_ab l^a c^b`` (e:taug_bab)."""
        return dot(self.l_alpha, self.surface.b_ab * self.c_alpha)

    @property
    def kappa_g(self):
        """Geodesic curvature ``kappa_g = bbar_ab l^a l^b`` (e:kg1)."""
        return dot(self.l_alpha, self.bbar_ab * self.l_alpha)

    @property
    def kappa_g_Gamma(self):
        """Christoffel part ``l^ab c_g S^g_ab``, ``S = Gamma - Gamma_0`` (e:kgok).

        Alone, this is the straight-fibre formula (e:kg2).
        """
        S_ = self.surface.Gamma - self.ref_surface.Gamma
        return self.l_alpha[al] * self.l_alpha[be] * self.c_cov[ga] * S_[ga, al, be]

    @property
    def kappa_g_L(self):
        """Director-gradient part ``lambda^-1 c_a l^b L^a_;b``,
        ``L^a_;b = A^a . L_,b`` (e:kgok)."""
        L_semicolon = self.ref_surface.a_con.T * grad(self.L)  # [L^alpha_;beta]
        return dot(self.c_cov, L_semicolon * self.l_alpha) / self.lam

    @property
    def curvature_vector(self):
        """``l_,s = l^alpha l_,alpha`` (e:ells2), from the derivative of ``l``."""
        return grad(self.l) * self.l_alpha

    @property
    def kappa_p(self):
        """Principal curvature ``kappa_p = |l_,s|`` (Table 1)."""
        v = self.curvature_vector
        return sqrt(dot(v, v))

    # -- reference state and curvature changes (e:abscurvature)-(e:normcurvature)
    @cached_property
    def reference(self) -> "Fibre":
        """The same family on the reference surface: ``L, c_0, Bbar, kappa^0``."""
        return Fibre(self.ref_surface, self.ref_surface, self.L_alpha)

    def curvature(self, mode: str):
        """``kappa_n``, ``kappa_g`` or ``tau_g`` for ``mode`` in :data:`MODES`."""
        return {"normal": self.kappa_n, "geodesic": self.kappa_g, "torsion": self.tau_g}[mode]

    def curvature_change(self, mode: str, measure: str):
        """Change of curvature ``mode`` (:data:`MODES`) by ``measure`` (:data:`MEASURES`).

        ====================  ==============  ====================  ==========================
        mode                  absolute        stretch_excluded      nominal
        ====================  ==============  ====================  ==========================
        normal                kn - kn0        kn lam - kn0          kn lam^2 - kn0
        geodesic              kg - kg0        kg lam - kg0          kg lam^2 - kg0
        torsion               tg - tg0        tg lam - tg0          b_ab c0^a L^b - tg0
        ====================  ==============  ====================  ==========================

        (e:abscurvature), (e:dilcurvature), (e:normcurvature); Table 1.  Units 1/length.
        """
        if mode not in MODES or measure not in MEASURES:
            raise ValueError(f"curvature change needs mode in {MODES} and measure in {MEASURES}, "
                             f"got {mode!r}, {measure!r}")
        if measure == "nominal":
            # Lambda^0 = 1: the reference's nominal curvature is kappa^0 itself
            return self.nominal_curvature(mode) - self.reference.nominal_curvature(mode)
        ref = self.reference.curvature(mode)
        if measure == "absolute":
            return self.curvature(mode) - ref
        return self.curvature(mode) * self.lam - ref

    def nominal_curvature(self, mode: str):
        """The current term of the nominal measures (e:normcurvature), written
        without the ``lam`` that cancels, so that its derivatives carry none
        (units 1/length): ``K_n = kappa_n lam^2 = b_ab L^a L^b`` (e:Kn_bab),
        ``K_g = kappa_g lam^2 = bbar_ab L^a L^b`` (e:kg1) and ``T_g = b_ab c0^a L^b``.
        Each is a function of the strain measures ``b_ab``, ``bbar_ab`` (e:WEKoo)."""
        L = self.L_alpha
        if mode == "torsion":
            return dot(self.reference.c_alpha, self.surface.b_ab * L)
        return dot(L, (self.bbar_ab if mode == "geodesic" else self.surface.b_ab) * L)


class Kinematics:
    """All kinematic quantities of a deformed fibrous shell.

    Parameters
    ----------
    X : UFL 3-vector expression of ``xi`` -- the reference map (length units).
    u : UFL 3-vector -- the displacement, a ``Function`` or an expression.
    directions : list of reference fibre directions ``D_i^alpha``
        (see :class:`Fibre`), one per family.
    hessian_variable : if true, the current ``x_,ab`` is the ``ufl.variable``
        ``self.G``, for ``ufl.diff(W, kin.G)``.
    """

    def __init__(self, X, u, directions=(), hessian_variable=False):
        self.reference = Surface(X)
        self.G = ufl.variable(grad(grad(X + u))) if hessian_variable else None
        self.current = Surface(X + u, self.G)
        self.fibres = [Fibre(self.current, self.reference, D) for D in directions]

    # -- surface strain measures (Table 2, (e:Kten)) ----------------------------
    @property
    def C(self):
        """Mixed components ``C^alpha_beta = A^alpha gamma a_gamma beta``."""
        return self.reference.a_AB * self.current.a_ab

    @property
    def I1(self):
        """``I1 = A^ab a_ab`` (Table 2)."""
        return inner(self.reference.a_AB, self.current.a_ab)

    @property
    def J(self):
        """Area change ``J = sqrt(det a / det A)`` (Table 2)."""
        return sqrt(det(self.current.a_ab) / det(self.reference.a_ab))

    @property
    def E_ab(self):
        """Green–Lagrange strain ``E_ab = (a_ab - A_ab)/2`` (e:bEtensor)."""
        return 0.5 * (self.current.a_ab - self.reference.a_ab)

    @property
    def K_ab(self):
        """Change of out-of-plane curvature ``K_ab = b_ab - B_ab`` (e:Kten)."""
        return self.current.b_ab - self.reference.b_ab

    def Kbar_ab(self, k: int):
        """Change of in-plane curvature of family ``k``: ``bbar_ab - Bbar_ab`` (e:Ktenb)."""
        f = self.fibres[k]
        return f.bbar_ab - f.reference.bbar_ab

    def gamma(self, k: int, m: int):
        """Nominal angle measure ``gamma_km = a_ab L_k^a L_m^b`` (Table 2)."""
        return dot(self.fibres[k].L_alpha, self.current.a_ab * self.fibres[m].L_alpha)

    def gamma0(self, k: int, m: int):
        """Reference value ``gamma^0_km = A_ab L_k^a L_m^b``."""
        return dot(self.fibres[k].L_alpha, self.reference.a_ab * self.fibres[m].L_alpha)

    def gamma_hat(self, k: int, m: int):
        """Absolute angle cosine ``hat gamma_km = l_k . l_m`` (Table 2)."""
        return dot(self.fibres[k].l_alpha, self.current.a_ab * self.fibres[m].l_alpha)

    def shear_angle(self, k: int = 0, m: int = 1):
        """Change of the angle between families ``k`` and ``m`` in radians:
        ``acos(hat gamma^0_km) - acos(hat gamma_km)`` (positive when they close)."""
        return ufl.acos(self.gamma0(k, m)) - ufl.acos(self.gamma_hat(k, m))
