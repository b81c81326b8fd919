"""C¹ continuity by a variationally consistent C0 interior penalty (C0-IP).

The position ``x = X + u`` is only C0 across element edges, so its Hessian
carries an edge Dirac ``-j nu_a nu_b delta_E`` with the normal-derivative jump
``j = jump(grad(x), nu) = (x_,a^+ - x_,a^-) nu+^a`` (``nu+`` points from the
``+`` into the ``-`` cell; ``shared/notes/C1-INTERIOR-PENALTY.md``).  For each
effect whose energy ``W`` sees ``x_,ab`` (bending, torsion, in-plane bending),
with ``P = dW/dx_,ab`` and the reference area ratio ``sqrt(det A)``:

    residual_E = - int_E {sqrt(A) P} : (dj (x) nu (x) nu) ds
                 + d/du [ int_E alpha / h 1/2 {sqrt(A) D(nu)} ({q} . j)^2 ds ] [v]

    residual_E = - int_E {sqrt(A) P} : (dj (x) nu (x) nu) ds
                 + int_E alpha / h {sqrt(A) D(nu)} ({q} . j) ({q} . dj) ds

The first line is the consistency term: a smooth solution satisfies the
discrete equations (it is the edge part of ``int P : delta x_,ab``).  It is
the *incomplete* variant: the symmetrising term ``{dP[v]} : (j nu nu)`` is
left out, so the Jacobian needs one derivative of ``P`` rather than two
(the symmetric form did not compile in 30 min for the full model).  The
second line penalises only the jump component along the director ``q``
(``n`` or ``c_i``) that the effect resists, with its reference-state
stiffness ``D(nu)``: a membrane-only scene gets no edge terms at all.  The
penalty is written as a residual, not as the derivative of
``alpha/2h D (q . j)^2``: that derivative would add ``(q . j)(dq[v] . j)``,
of order ``j^2``, and the second derivatives of ``q`` to the Jacobian, the
largest part of the edge kernels (the full two-family model compiles in 54 s
instead of 86 s).  The Jacobian is the exact derivative of this residual.

Clamped and symmetry edges use the same terms with the exterior side
replaced by the prescribed slope (Nitsche): ``j = (grad(x) - grad(x_D)) nu``.
"""
from __future__ import annotations

import ufl
from ufl import avg, dot, grad, jump

i, = ufl.indices(1)
al, be = ufl.indices(2)


def double_force(effect, kin):
    """``P = dW/dx_,ab``: the effect's closed form, or UFL's derivative if the
    kinematics carry the Hessian as a variable (slower to compile)."""
    if effect.P is not None:
        return effect.P
    if kin.G is None:
        raise ValueError(f"{effect.name}: a second-order effect needs its double force P = dW/dx_,ab in "
                         "closed form, or kinematics built with hessian_variable=True")
    return ufl.diff(effect.W, kin.G)


def _consistency(P_weighted, dj, nu):
    return -P_weighted[i, al, be] * dj[i] * nu[al] * nu[be]


def interior_edges(effect, kin, u, v, alpha, consistent: bool, dS, h):
    """Residual (UFL 1-form in ``v``) of one second-order ``effect`` on interior
    edges; ``h`` is the cell size (a DG0 function)."""
    nu = ufl.FacetNormal(u.ufl_domain())
    sqrtA = kin.reference.area_ratio
    j, dj = jump(grad(u), nu), jump(grad(v), nu)
    form = 0
    if consistent:
        form += _consistency(avg(sqrtA * double_force(effect, kin)), dj, nu("+")) * dS
    penalty = 0
    for term in effect.penalties:
        q = avg(term.director)
        penalty += avg(sqrtA * term.stiffness(nu)) * dot(q, j) * dot(q, dj)
    return form + alpha / avg(h) * penalty * dS


def nitsche_edge(effect, kin, u, v, slope_target, alpha, consistent: bool, ds, h, out_of_plane_only: bool):
    """Residual of ``effect`` on a boundary edge where ``x_,nu`` is prescribed.

    ``slope_target`` is the prescribed displacement expression ``u_D`` whose
    normal derivative the solution must match (clamped edge), or ``u`` itself
    (with ``out_of_plane_only``) for a symmetry edge, where only ``n . j``
    (``j`` measured against the unrotated slope) is constrained.
    """
    nu = ufl.FacetNormal(u.ufl_domain())
    sqrtA = kin.reference.area_ratio
    target_slope = grad(slope_target) if slope_target.ufl_domain() is not None else ufl.zero((3, 2))
    j = (grad(u) - target_slope) * nu
    dj = grad(v) * nu
    form = 0
    if consistent:
        form += _consistency(sqrtA * double_force(effect, kin), dj, nu) * ds
    penalty = 0
    for term in effect.penalties:
        if out_of_plane_only and term.director is not kin.current.n:
            continue
        q = term.director
        penalty += sqrtA * term.stiffness(nu) * dot(q, j) * dot(q, dj)
    return form + alpha / h * penalty * ds
