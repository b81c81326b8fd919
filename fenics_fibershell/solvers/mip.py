"""Newton with the strains held at the quadrature points: the mixed-integration-point
(MIP) Newton of Magisano, Leonetti & Garcea, "How to improve efficiency and robustness
of the Newton method in geometrically non-linear structural problem discretized via
displacement-based finite elements", Comput. Methods Appl. Mech. Eng. 313 (2017).

Every built-in energy density is a function ``W(e)`` of the theory's strain measures
``e = (a_ab, b_ab, bbar^i_ab)`` (e:WEKoo).  Standard Newton takes the geometric part
of the tangent, ``W'(e) : D2e[du, v]``, with the stresses of the current iterate.
After a large-rotation step the iterate's strains carry the spurious stretch of a
linearised rotation, and with a membrane stiffness 1e3-1e4 times the bending one
those stresses spoil the next tangent (the roll-up: 11-13 iterations per 45 deg).

MIP makes the strains at the quadrature points unknowns ``e*`` of their own, with
``e* = e(u)`` imposed point by point.  Newton on ``(u, e*)``, ``e*`` eliminated
locally, has the tangent

    K(u, e*) = int [ De[du] : W''(e*) : De[v] + W'(e*) : D2e[du, v] ] sqrt(A) dA   (a)

and moves the strains by the linearised increment,

    e*_(k+1) = e(u_k) + De(u_k)[u_(k+1) - u_k],                                     (b)

not to ``e(u_(k+1))``: the stresses in the next tangent are the extrapolated ones.
Before the first iteration of a load step that starts from a predictor, (b)
linearises ``e`` along the whole predictor increment.  After two converged states
``u_(n-1)``, ``u_n`` the metric takes the secant along the load path instead
(``t_(n-1)``, ``t_n`` -> ``t_(n+1)``), the curvatures keep (b):

    a*_ab = a_ab(u_n) + (t_(n+1) - t_n) / (t_n - t_(n-1)) (a_ab(u_n) - a_ab(u_(n-1))).   (c)

(c) is the metric's own secant predictor.  Measured (docs/cost.md): on the roll-up's
step from the half circle the first tangent with (b) was nearly singular (smallest
singular value 8.2e-4 against 3.3e-3 to 2.4e-2 in the other steps; the Newton correction
0.66 of the predictor increment against 0.2) and the attempt diverged; with (c) every
step of the 8 converges from the tangent in 4-6, and over 20 variants of the roll-up
and pure bending the iterations fell from 743 to 683.  With (c) on the curvatures too,
pure bending took 1-4 iterations more in 5 of 7 variants: their linearisation along
the predictor is the better guess.  A step from the last state keeps (b): its first
tangent is the exact one there.

The residual stays the displacement-based ``F(u)``; the mixed one differs from it by
``W'(e(u)) - W'(e*) - W''(e*) (e(u) - e*)``, zero for ``W`` quadratic in ``e``
(Koiter, fibre stretching) and of second order in the gap ``e(u) - e*``, itself
``O(|du|^2)``, otherwise.  So the converged state is the same, and at ``e* = e(u)``
(a) is the exact tangent: the stability check, the tangent predictor and every
assembly outside a Newton solve see the standard Jacobian.

MIP replaces the cell tangents of the effects whose ``W`` is a function of the
strain measures alone (every built-in term but the multiplier constraints, which
see the multipliers); their interior-penalty edge terms, the constraints, contact
and the loads keep theirs.
"""
from __future__ import annotations

import ufl
from ufl.algorithms import extract_coefficients
from ufl.algorithms.map_integrands import map_integrand_dags
from ufl.corealg.multifunction import MultiFunction

from fenics_fibershell import compat


def _components(measure) -> list:
    """The independent components ``(11, 12, 22)`` of a symmetric 2x2 tensor."""
    return [measure[0, 0], measure[0, 1], measure[1, 1]]


METRIC = 0      # the index of a_ab in StrainPoints.measures


class StrainPoints:
    """The strain measures ``e*`` at the quadrature points of the effects' cell
    integrals (one quadrature function per measure and quadrature degree), and the
    MIP tangents (a) built on them.

    ``e*`` follows the state (``e* = e(u)``) at every Jacobian assembly unless
    :meth:`extrapolate` has set it by (b) for the next one (``held``)."""

    def __init__(self, problem):
        self.problem = problem
        kin = problem.kin
        self.measures = [kin.current.a_ab, kin.current.b_ab] + [f.bbar_ab for f in kin.fibres]
        self.increment = compat.function(problem.W, "strain_increment")
        self.held = False
        self._points = {}      # quadrature degree -> {measure index: [function of e*, expression of (b)]}

    @property
    def measures_held(self) -> set:
        """Indices into ``measures`` of those held at quadrature points (seen by a MIP term)."""
        return {k for points in self._points.values() for k in points}

    def uses(self, effect) -> list | None:
        """The indices of the measures ``effect.W`` depends on, or None if ``W`` is
        not a function of the strain measures alone (it keeps its tangent)."""
        domain = self.problem.mesh.ufl_domain()
        space = ufl.FunctionSpace(domain, ufl.TensorElement("DG", domain.ufl_cell(), 0, shape=(2, 2)))
        placeholders = [ufl.Coefficient(space) for _ in self.measures]
        seen = extract_coefficients(ufl.replace(effect.W, dict(zip(self.measures, placeholders))))
        if self.problem.state in seen:
            return None
        return [k for k, c in enumerate(placeholders) if c in seen]

    def tangent_of(self, effect, jacobian):
        """``jacobian`` (an effect's expanded tangent form) with its cell part replaced by
        the MIP tangent (a), if ``effect.W`` is a function of the strain measures alone."""
        used = self.uses(effect)
        if used is None:
            return jacobian
        edges = [i for i in jacobian.integrals() if i.integral_type() != "cell"]
        cells = self._tangent(effect, used)
        return cells + ufl.Form(edges) if edges else cells

    def _tangent(self, effect, used):
        """The MIP cell tangent (a) of ``effect``, which sees the measures ``used``."""
        p = self.problem
        degree = p.quadrature_degree_of(effect)
        dx = p.dx(degree=degree)
        stars = [ufl.variable(m) for m in self._stars(degree, used)]
        W = ufl.replace(effect.W, {self.measures[k]: s for k, s in zip(used, stars)})
        stresses = [ufl.diff(W, s) for s in stars]                      # W'(e*)
        measures = [self.measures[k] for k in used]

        def De(w):
            return [ufl.derivative(m, p.state, w) for m in measures]

        work = sum(ufl.inner(s, d) for s, d in zip(stresses, De(p.trial)))
        material = sum(ufl.inner(ufl.diff(work, s), d) for s, d in zip(stars, De(p.test)))
        geometric = ufl.derivative(ufl.derivative(sum(ufl.inner(s, m) for s, m in zip(stresses, measures)),
                                                  p.state, p.test), p.state, p.trial)
        area = p.kin.reference.area_ratio
        return map_integrand_dags(_StripVariables(), ufl.algorithms.expand_derivatives((material + geometric) * area * dx))

    def _stars(self, degree, used) -> list:
        """``e*`` of the measures ``used`` at the points of ``degree``, as 2x2 tensors:
        one quadrature function per measure, so that two families' terms that differ
        only in their constants still share one kernel."""
        points = self._points.setdefault(degree, {})
        stars = []
        for k in used:
            if k not in points:
                space = compat.quadrature_space(self.problem.mesh, degree, 3)
                points[k] = [compat.function(space, f"strain_points_{degree}_{k}"), None]
            e = points[k][0]
            stars.append(ufl.as_matrix([[e[0], e[1]], [e[1], e[2]]]))
        return stars

    def compile(self) -> None:
        """The expressions of (b) at the points of each degree (JIT)."""
        p = self.problem
        for degree, points in self._points.items():
            for k, entry in points.items():
                m = self.measures[k]
                linearised = m + ufl.derivative(m, p.state, self.increment)
                entry[1] = compat.quadrature_expression(ufl.as_vector(_components(linearised)), p.mesh, degree)

    def extrapolate(self, base, x, path=None) -> None:
        """``e* = e(base) + De(base)[x - base]`` (b), held for the next Jacobian, and
        the metric's by (c) if ``path = ((u_(n-1), u_n), ratio)`` is given (``u_n`` is
        ``base``, ``ratio`` the new step over the last); the state is left at ``base``."""
        metric_path = None if path is None else self._metric_along(*path)
        increment = x.copy()
        increment.axpy(-1.0, base)
        compat.ghost_update(increment)
        compat.assign_vector(self.increment, increment)
        increment.destroy()
        compat.ghost_update(base)
        compat.assign_vector(self.problem.state, base)
        self._evaluate()
        if metric_path is not None:
            for function, values in zip(self._metric_functions(), metric_path):
                function.x.array[:] = values
        self.held = True

    def _metric_along(self, states, ratio) -> list:
        """``a_ab`` at the points by (c) from the converged ``states = (u_(n-1), u_n)``."""
        self.increment.x.array[:] = 0.0
        values = []
        for state in states:
            compat.ghost_update(state)
            compat.assign_vector(self.problem.state, state)
            for points in self._points.values():
                if METRIC in points:
                    compat.evaluate_at_points(*points[METRIC])
            values.append([function.x.array.copy() for function in self._metric_functions()])
        return [now + ratio * (now - before) for before, now in zip(*values)]

    def _metric_functions(self) -> list:
        """The quadrature functions of ``a_ab``, one per degree that holds it."""
        return [points[METRIC][0] for points in self._points.values() if METRIC in points]

    def follow(self) -> None:
        """``e* = e(u)`` at the present state, unless :meth:`extrapolate` holds it."""
        if not self.held:
            self.increment.x.array[:] = 0.0
            self._evaluate()

    def release(self) -> None:
        """Let ``e*`` follow the state again (after a Newton solve)."""
        self.held = False

    def _evaluate(self) -> None:
        for points in self._points.values():
            for function, expression in points.values():
                compat.evaluate_at_points(function, expression)


class _StripVariables(MultiFunction):
    """``ufl.algorithms.strip_variables`` on the expression DAG, each node once: UFL's
    own walks it as a tree, which took 63 s per effect on the bias extension's
    in-plane bending (111 million visits, measured under cProfile)."""
    expr = MultiFunction.reuse_if_untouched

    def variable(self, o, expression, label):
        return expression
