"""C¹ continuity by a variationally consistent C0 interior penalty (C0-IP).

The position ``x = X + u`` is only C0 across element edges, so its Hessian
carries an edge Dirac ``-j nu_a nu_b delta_E`` with the normal-derivative jump
``j = jump(grad(x), nu) = (x_,a^+ - x_,a^-) nu+^a`` (``nu+`` points from the
``+`` into the ``-`` cell; ``shared/notes/C1-INTERIOR-PENALTY.md``).  For each
effect whose energy ``W`` sees ``x_,ab`` (bending, torsion, in-plane bending),
with ``P = dW/dx_,ab`` and the reference area ratio ``sqrt(det A)``:

    residual_E = - int_E {sqrt(A) P} : (dj (x) nu (x) nu) ds                 (consistency)
                 - int_E {sqrt(A) dP[v]} : (j (x) nu (x) nu) ds             (symmetrising)
                 + int_E alpha / h_E {sqrt(A) D(nu)} ({q} . j) ({q} . dj) ds (penalty)

The consistency term makes a smooth solution satisfy the discrete equations
(it is the edge part of ``int P : delta x_,ab``).  The symmetrising term
vanishes for it too (``j = 0``); with it the linearised operator is the
symmetric (SIPG-type) one, *adjoint consistent*, so outputs and the L2 error
gain orders by duality (Brenner & Sung, J. Sci. Comput. 22 (2005): h^(k+1)
for k >= 3).  Its tangent ``dP[v]`` is taken at a linearisation state, which
makes the variants of :data:`VARIANTS`: ``lagged`` evaluates it at a copy of
the current state that the Jacobian does not differentiate, so the residual
is the symmetric one while the Jacobian needs no second derivative of ``P``
(it leaves out ``d2P[v, du] : j``, of the order of the jump: Newton keeps its
iteration counts); ``symmetric`` differentiates it (the literal route whose
full-model Jacobian did not compile: ``shared/notes/C1-INTERIOR-PENALTY.md``);
``reference`` takes it at the reference state (exact for a geometrically
linear problem); ``incomplete`` leaves it out (IIPG, energy-norm orders
only); ``penalty`` keeps the penalty alone (inconsistent: it stalls).  The
penalty acts only on the jump component along the director ``q`` (``n`` or
``c_i``) that the effect resists, with its reference-state stiffness
``D(nu)``: a membrane-only scene gets no edge terms at all.  On interior
edges it is written as a residual, not as the derivative of
``alpha/2h D (q . j)^2``: that derivative would add ``(q . j)(dq[v] . j)``,
of order ``j^2``, and the second derivatives of ``q`` to the Jacobian, the
largest part of the edge kernels.  The Jacobian is the exact derivative of
each residual except for ``lagged``'s one term.

Boundary edges where the slope is imposed use the same terms with the
exterior side replaced (Nitsche), for *every* director an effect resists:

* clamped: the prescribed slope, ``j = (grad(u) - grad(u_D)) nu``.  The
  clamp fixes the directors, not the stretch across the edge, so only
  ``C_q = q . j`` vanishes for the exact solution: the symmetrising term is
  ``-d lambda_q[v] C_q`` with the couple ``lambda_q`` conjugate to ``C_q``
  (for ``n``, ``m_q (x_,nu . t_D)/|t_D|^2``, since ``n . x_,nu = 0``), and the
  penalty is the exact derivative of ``alpha/2h D C_q^2`` (measured: pure
  bending P3 order 2.9 with all of ``j``, 4.0 with this; docs/accuracy.md);
* symmetry about the plane with unit normal ``e``: the mirror image.  The
  theory's edge work ``int dn . M + sum_i dc_i . Mbar_i ds`` (e:Giie) pairs
  the couples with the directors' rotations; on a symmetry plane ``x_,nu`` is
  parallel to ``e``, so ``n`` and every self-symmetric ``c_i`` lie in the plane
  and their rotations out of it, ``q . Pi x_,nu`` with ``Pi = I - e e``, are
  the essential conditions, while the couples that pair with them are
  reactions.  Restricting the interior-edge terms of the whole (mirrored)
  shell to mirror-symmetric fields gives, per unit of the half's edge,
  ``j = Pi x_,nu`` with the one-sided ``P`` and twice the interior penalty
  (the mirror jump is ``2 Pi x_,nu`` and the half owns half the edge).  So a
  symmetric half reproduces the whole on a mirror-symmetric mesh
  (``tests/test_symmetry.py``); ``docs/benchmarks.md`` has the derivation.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import ufl
from ufl import avg, dot, grad, jump

from fenics_fibershell.theory.energy import DoubleForce

i, = ufl.indices(1)
al, be = ufl.indices(2)

# The edge-term variants, from the inconsistent baseline to the adjoint-consistent
# (symmetric) ones; ``docs/accuracy.md`` has their orders and compile times.
VARIANTS = {
    "penalty": "penalty only: inconsistent, stalls (baseline for studies)",
    "incomplete": "consistency term, no symmetrising term (IIPG): energy-norm orders only",
    "reference": "symmetrising term with the reference-state tangent of P: adjoint consistent for the "
                 "linearised problem about the reference",
    "lagged": "symmetrising term with the tangent of P at the current state; the Jacobian leaves out its "
              "derivative, an O(j) term: the discrete solution is the symmetric one",
    "symmetric": "symmetrising term with its exact Jacobian (SIPG): second derivatives of P",
}


@dataclass
class InteriorPenalty:
    """The edge terms' settings: ``variant`` (a key of :data:`VARIANTS`), the
    penalty factor ``alpha`` (dimensionless, a Constant), the penalty length ``h``
    (:func:`cell_height`) and ``tangent(P)``: the variation ``dP[v]`` at the
    variant's linearisation state (the symmetrising term's)."""
    variant: str
    alpha: object
    h: object
    tangent: Callable

    @property
    def consistent(self) -> bool:
        return self.variant != "penalty"

    @property
    def symmetrised(self) -> bool:
        return self.variant not in ("penalty", "incomplete")


def cell_height(mesh):
    """The height of a cell normal to the facet being integrated over,
    ``2 |K| / |E| = |det J| / |J t_E|`` (parameter length, pointwise on curved cells).

    It is the length of the trace inequality ``|w|_E^2 <= C |E|/|K| |w|_K^2``
    that the penalty has to beat, so on stretched cells it follows the thin
    direction where the cell diameter would follow the long one.  Interior
    edges take the harmonic mean of the two cells' heights (:func:`edge_length`)."""
    J_E = ufl.geometry.FacetJacobian(mesh)
    return abs(ufl.geometry.JacobianDeterminant(mesh)) / ufl.sqrt(J_E[0, 0] ** 2 + J_E[1, 0] ** 2)


def edge_length(h):
    """Harmonic mean ``2 h+ h- / (h+ + h-)`` of the cell heights on an interior
    edge: within a factor 2 of the smaller one, which sets the trace constant."""
    return 2 * h("+") * h("-") / (h("+") + h("-"))


def double_force(effect, kin):
    """``P = dW/dx_,ab``: the effect's closed form (an :class:`energy.DoubleForce`
    or a tensor), or UFL's derivative if the kinematics carry the Hessian as a
    variable (slower to compile)."""
    if effect.P is not None:
        return effect.P
    if kin.G is None:
        raise ValueError(f"{effect.name}: a second-order effect needs its double force P = dW/dx_,ab in "
                         "closed form, or kinematics built with hessian_variable=True")
    return ufl.diff(effect.W, kin.G)


def across(P, nu):
    """``P^i_ab nu^a nu^b`` (a 3-vector) of a double force ``P``, contracted with
    the normal before ``P``'s factors meet the arguments (:class:`energy.DoubleForce`)."""
    if isinstance(P, DoubleForce):
        return P.across(nu)
    return ufl.as_vector(P[i, al, be] * nu[al] * nu[be], i)


def _consistency(P_across, dj):
    """``-P : (dj (x) nu (x) nu) = -(P : nu nu) . dj`` from ``P_across = P : nu nu``
    (:func:`across`): the edge part of ``int P : delta x_,ab``; with ``P -> dP[v]``
    and ``dj -> j`` it is the symmetrising term."""
    return -dot(P_across, dj)


def interior_edges(effect, kin, u, v, ip: InteriorPenalty, dS):
    """Residual (UFL 1-form in ``v``) of one second-order ``effect`` on interior edges."""
    nu = ufl.FacetNormal(u.ufl_domain())
    sqrtA = kin.reference.area_ratio
    j, dj = jump(grad(u), nu), jump(grad(v), nu)
    form = 0
    if ip.consistent:
        # P : nu nu is even in nu, so each side may take its own normal
        P_across = sqrtA * across(double_force(effect, kin), nu)
        form += _consistency(avg(P_across), dj)
        if ip.symmetrised:
            form += _consistency(avg(ip.tangent(P_across)), j)
    penalty = 0
    for term in effect.penalties:
        q = avg(term.director)
        penalty += avg(sqrtA * term.stiffness(nu)) * dot(q, j) * dot(q, dj)
    return (form + ip.alpha / edge_length(ip.h) * penalty) * dS


def clamped_edge(effect, kin, u, v, u_D, ip: InteriorPenalty, ds):
    """Residual of ``effect`` on a clamped edge: the directors ``q`` the effect
    resists keep ``q . (x_,nu - t_D) = 0``, with ``t_D`` the slope of ``X + u_D``
    (``u_D`` a UFL 3-vector; a constant one means the reference slope)."""
    nu = ufl.FacetNormal(u.ufl_domain())
    target_slope = grad(u_D) if u_D.ufl_domain() is not None else ufl.zero((3, 2))
    j = (grad(u) - target_slope) * nu
    x_nu, t_D = grad(kin.current.x) * nu, grad(kin.reference.x) * nu + target_slope * nu

    def symmetrising(P):
        # The clamp fixes directors, not the stretch across the edge, so of j only
        # C_q = q . j vanishes for the exact solution; the symmetrising term is
        # -d lambda_q[v] C_q with lambda_q the couple conjugate to C_q.  For q = n
        # (n . x_,nu = 0) the consistency term -m_q n . dj equals -lambda_q dC_q at
        # lambda_q = m_q (x_,nu . t_D) / |t_D|^2, m_q = P : (q nu nu).
        form = 0
        for term in effect.penalties:
            q = term.director
            m = dot(across(P, nu), q)
            if q is kin.current.n:
                m = m * dot(x_nu, t_D) / dot(t_D, t_D)
            form += -ip.tangent(kin.reference.area_ratio * m) * dot(q, j)
        return form
    # For the same reason the penalty is the exact derivative of alpha/2h D C_q^2
    # here: j keeps an O(1) stretch part that dq[v] sees, unlike on interior edges.
    rotation = {term.director: ip.tangent(term.director) for term in effect.penalties} \
        if ip.variant in ("lagged", "symmetric") else {}
    return _slope_edge(effect, kin, j, grad(v) * nu, nu, ip, 1, ds, symmetrising, rotation)


def symmetry_edge(effect, kin, v, plane_normal, ip: InteriorPenalty, ds):
    """Residual of ``effect`` on an edge in the symmetry plane with unit normal
    ``plane_normal`` (a 3-vector): the slope across the edge stays along the
    normal, ``Pi x_,nu = 0`` with ``Pi = I - e e``, in the directions the effect
    resists (mirror derivation in the module docstring)."""
    nu = ufl.FacetNormal(v.ufl_domain())
    Pi = ufl.Identity(3) - ufl.outer(plane_normal, plane_normal)
    j = Pi * grad(kin.current.x) * nu                   # zero for a mirror-symmetric solution
    symmetrising = lambda P: _consistency(ip.tangent(kin.reference.area_ratio * across(P, nu)), j)
    return _slope_edge(effect, kin, j, Pi * grad(v) * nu, nu, ip, 2, ds, symmetrising, {})


def _slope_edge(effect, kin, j, dj, nu, ip, penalty_factor, ds, symmetrising, rotation):
    """The edge terms with ``j`` the slope mismatch, ``dj`` its variation without
    the directors' (``rotation``: director -> ``dq[v]``, where that counts) and
    ``symmetrising(P)`` the symmetrising term."""
    sqrtA = kin.reference.area_ratio
    form = 0
    if ip.consistent:
        P = double_force(effect, kin)
        form += _consistency(sqrtA * across(P, nu), dj)
        if ip.symmetrised:
            form += symmetrising(P)
    penalty = 0
    for term in effect.penalties:
        q = term.director
        variation = dot(q, dj) + (dot(rotation[q], j) if q in rotation else 0)
        penalty += sqrtA * term.stiffness(nu) * dot(q, j) * variation
    return (form + penalty_factor * ip.alpha / ip.h * penalty) * ds
