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
(with both, the full model's facet Jacobian was still in gcc after 980 s of
CPU and was killed: ``shared/notes/C1-INTERIOR-PENALTY.md``).  The
second line penalises only the jump component along the director ``q``
(``n`` or ``c_i``) that the effect resists, with its reference-state
stiffness ``D(nu)``: a membrane-only scene gets no edge terms at all.  The
penalty is written as a residual, not as the derivative of
``alpha/2h D (q . j)^2``: that derivative would add ``(q . j)(dq[v] . j)``,
of order ``j^2``, and the second derivatives of ``q`` to the Jacobian, the
largest part of the edge kernels (the full two-family model compiles in 54 s
instead of 86 s).  The Jacobian is the exact derivative of this residual.

Boundary edges where the slope is imposed use the same terms with the
exterior side replaced (Nitsche), for *every* director an effect resists:

* clamped: the prescribed slope, ``j = (grad(u) - grad(u_D)) nu``;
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


def clamped_edge(effect, kin, u, v, u_D, alpha, consistent: bool, ds, h):
    """Residual of ``effect`` on a clamped edge: ``x_,nu`` equals the slope of
    the prescribed displacement ``u_D`` (a UFL 3-vector; a constant one means
    the reference slope)."""
    nu = ufl.FacetNormal(u.ufl_domain())
    target_slope = grad(u_D) if u_D.ufl_domain() is not None else ufl.zero((3, 2))
    return _slope_edge(effect, kin, (grad(u) - target_slope) * nu, grad(v) * nu, nu, alpha,
                       consistent, ds, h)


def symmetry_edge(effect, kin, v, plane_normal, alpha, consistent: bool, ds, h):
    """Residual of ``effect`` on an edge in the symmetry plane with unit normal
    ``plane_normal`` (a 3-vector): the slope across the edge stays along the
    normal, ``Pi x_,nu = 0`` with ``Pi = I - e e``, in the directions the effect
    resists (mirror derivation in the module docstring)."""
    nu = ufl.FacetNormal(v.ufl_domain())
    Pi = ufl.Identity(3) - ufl.outer(plane_normal, plane_normal)
    return _slope_edge(effect, kin, Pi * grad(kin.current.x) * nu, Pi * grad(v) * nu, nu, 2 * alpha,
                       consistent, ds, h)


def _slope_edge(effect, kin, j, dj, nu, alpha, consistent, ds, h):
    sqrtA = kin.reference.area_ratio
    form = 0
    if consistent:
        form += _consistency(sqrtA * double_force(effect, kin), dj, nu) * ds
    penalty = sum(sqrtA * term.stiffness(nu) * dot(term.director, j) * dot(term.director, dj)
                  for term in effect.penalties)
    return form + alpha / h * penalty * ds
