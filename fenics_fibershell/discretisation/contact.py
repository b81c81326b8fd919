"""Contact with rigid tools: analytic signed distances and a smooth penalty.

A tool is a rigid body bounded by a plane, sphere, cylinder or torus, written as
a signed distance ``phi(x)`` in UFL: positive outside the body, ``|grad phi| = 1``.
Together they make a punch (sphere), a die with a rounded opening (a plane with
a hole and a torus for the fillet) and a blank holder (a plane ring).  The tool's
reference point is an expression of the load parameter ``t`` (physical time in a
dynamic scene), so a moving tool needs no recompilation.

The sheet's faces lie ``offset`` (half the thickness) from its mid-surface, so the
gap is ``g = phi(x) - offset`` and the penetration ``d = -g``.  Non-penetration
``g >= 0`` is enforced by the energy ``Pi_c = int psi(d) dA_0`` (reference area)
with a force per reference area that is C^1 in the penetration:

    f(d) = 0                     d <= 0
    f(d) = eps d^2 / (2 s)        0 < d < s
    f(d) = eps (d - s/2)          d >= s

(``eps`` the penalty, force/length^3; ``s`` the smoothing length), so ``psi`` is C^2
and Newton's tangent, UFL's exact derivative of the residual, is continuous at
touch-down.  It is the force law of Kamensky et al. (2015, eq. 59; ShNAPr's
``ContactPlane``) shifted by ``s`` into the tool, so that a sheet resting on a tool
with zero gap feels no force and contact starts exactly at ``g = 0``.  ``s = 0``
is the quadratic (Macaulay) penalty ``eps/2 <d>^2``, the default: below the force
``eps s / 2`` the smoothed law is soft (tangent ``eps d / s``), so ``s`` must stay
well below the penetration ``p / eps`` the expected pressures ``p`` cause, or the
contact turns compliant there (docs/contact.md).  The force on the sheet is
``f grad(phi)``, pushing it out of the tool.

Friction is regularised Coulomb on the slip since the last converged step,
``Delta g_T = P_T [(x - x_n) - (c - c_n)]`` (``P_T = I - n n``, ``x_n`` and ``c_n`` the
sheet and the tool reference point then: the slip history): the traction on the
sheet is ``t_T = -mu f Delta g_T / sqrt(|Delta g_T|^2 + delta^2)`` per reference area
(Wriggers 2006, Sec. 5.2; Oden & Pires 1983).  It reaches ``mu f`` once a step slips
by several ``delta``; below that it acts as a stiff tangential spring, so a held
sheet creeps by about ``delta`` per step.  It does no work in the energy balance of
a dynamic run.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from ufl import conditional, dot, gt, lt, sqrt

from fenics_fibershell import compat

# `penalty = "auto"`: eps = PENALTY_FACTOR (k_m / h^2 + k_b / h^4), k_m and k_b the
# scene's membrane (force/length) and bending (force x length) moduli and h the
# mean cell size (docs/contact.md).
PENALTY_FACTOR = 10.0
# `slip_regularisation = "auto"`: delta = SLIP_REGULARISATION h, a thousandth of a cell.
SLIP_REGULARISATION = 1e-3


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _radial(x, axis):
    """``x`` less its component along the unit ``axis``."""
    return x - dot(x, axis) * axis


def _length(v):
    return sqrt(dot(v, v))


def plane(x, c, normal):
    """Half-space below the plane through ``c`` with outward unit ``normal``: ``(phi, grad phi)``."""
    return dot(x - c, normal), normal


def annulus(x, c, normal, hole_radius=0.0, outer_radius=None):
    """Where a plane tool exists: ``hole_radius <= |radial distance from c| <=
    outer_radius`` (a die face with an opening, a holder ring); None: everywhere."""
    rho = _length(_radial(x - c, normal))
    conditions = ([gt(rho, hole_radius)] if hole_radius > 0.0 else []) + (
        [lt(rho, outer_radius)] if outer_radius is not None else [])
    return ufl.And(*conditions) if len(conditions) == 2 else (conditions[0] if conditions else None)


def _away(v):
    """``(|v|, v / |v|)``."""
    length = _length(v)
    return length, v / length


def sphere(x, c, radius):
    """Solid ball of ``radius`` about ``c``: ``(phi, grad phi)``."""
    distance, normal = _away(x - c)
    return distance - radius, normal


def cylinder(x, c, axis, radius):
    """Solid infinite cylinder of ``radius`` about the line through ``c`` along the
    unit ``axis``: ``(phi, grad phi)``."""
    distance, normal = _away(_radial(x - c, axis))
    return distance - radius, normal


def torus(x, c, axis, radius, minor_radius):
    """Solid torus about ``c``, its tube of ``minor_radius`` circling the unit ``axis``
    at ``radius`` (a die's rounded edge): ``(phi, grad phi)``."""
    r = x - c
    rho, outward = _away(_radial(r, axis))
    distance, normal = _away((rho - radius) * outward + dot(r, axis) * axis)   # from the tube's centre line
    return distance - minor_radius, normal


SHAPES = ("plane", "sphere", "cylinder", "torus", "mesh")


class SampledDistance:
    """The signed distance of a tool given as a surface mesh (:mod:`surface`) at the
    quadrature points of the contact forms, as data the forms read.

    :meth:`refresh` evaluates the tricubic field at the lookup points ``y = x - c``
    (the current position less the tool's reference point) into one quadrature
    function holding ``phi``, ``grad phi``, the Hessian and ``y`` itself.  The forms
    see the second-order Taylor expansion about ``y``,

        phi(x) = phi(y) + g . r + r . H r / 2,   grad phi(x) = g + H r,   r = (x - c) - y,

    equal to the field at the sampled state with its exact first and second
    derivatives there, so the residual is the field's and UFL's tangent the exact
    one.  Neither moving the tool nor re-sampling it recompiles anything."""

    SIZE = 13          # phi, grad phi (3), Hessian (6: 00 11 22 01 02 12), y (3)

    def __init__(self, field, mesh, degree: int, lookup):
        self.field, self.mesh, self.degree, self.lookup = field, mesh, degree, lookup
        self.data = compat.function(compat.quadrature_space(mesh, degree, self.SIZE), "tool_distance")
        self._expression = None         # compiled with the forms (compile)
        self._sampled_at = None         # the lookup points of the data
        self._nodal = {}                # Lagrange degree -> (data on the nodes, lookup there) for outputs

    def ufl(self, x, c, data=None):
        """``(phi, grad phi)`` at ``x`` for reference point ``c`` (UFL), from ``data``
        (default: the quadrature data)."""
        d = self.data if data is None else data
        g = ufl.as_vector([d[1], d[2], d[3]])
        H = ufl.as_matrix([[d[4], d[7], d[8]], [d[7], d[5], d[9]], [d[8], d[9], d[6]]])
        r = (x - c) - ufl.as_vector([d[10], d[11], d[12]])
        return d[0] + dot(g, r) + dot(r, H * r) / 2, g + H * r

    def compile(self) -> None:
        """The lookup points' expression at the quadrature points (JIT)."""
        self._expression = compat.quadrature_expression(self.lookup, self.mesh, self.degree)

    def refresh(self, nodes: bool = False) -> None:
        """Evaluate the field at the present lookup points (every local cell, ghosts
        included); with ``nodes`` also on the nodes of :meth:`at_nodes` (the outputs)."""
        if self._expression is None:
            self.compile()
        y = compat.evaluate_expression(self._expression, self.mesh)
        if self._sampled_at is None or not np.array_equal(y, self._sampled_at):   # the Jacobian after its residual
            self.data.x.array[:] = self._values(y)
            self._sampled_at = y
        if nodes:
            for data, lookup in self._nodal.values():
                self._refresh_nodes(data, lookup)

    def _values(self, y) -> np.ndarray:
        y = np.asarray(y).reshape(-1, 3)
        phi, g, H = self.field.evaluate(y)
        hessian = H[:, [0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        return np.column_stack([phi, g, hessian, y]).reshape(-1)

    def at_nodes(self, expression, degree: int):
        """``expression`` (UFL, on the quadrature data) with the data on the nodes of the
        degree-``degree`` Lagrange space instead, so that it can be interpolated there
        (the outputs' contact fields); refreshed by ``refresh(nodes=True)``."""
        if degree not in self._nodal:
            data = compat.function(compat.vector_space(self.mesh, degree, self.SIZE), "tool_distance_nodes")
            lookup = compat.function(compat.vector_space(self.mesh, degree))
            self._nodal[degree] = (data, (lookup, compat.interpolation_expression(self.lookup, lookup.function_space)))
            self._refresh_nodes(*self._nodal[degree])
        return ufl.replace(expression, {self.data: self._nodal[degree][0]})

    def _refresh_nodes(self, data, lookup) -> None:
        function, expression = lookup
        function.interpolate(expression)
        data.x.array[:] = self._values(function.x.array)


def signed_distance(spec: dict, x, c, sampled: SampledDistance | None = None):
    """``(phi, grad phi, where)`` of the scene's tool table ``spec`` (validated) at
    reference point ``c``: ``where`` is the UFL condition of the tool's extent, or None.
    ``side = "inside"`` keeps the sheet inside the surface instead (a cup die).  A
    ``mesh`` tool reads its ``sampled`` distance."""
    shape, where = spec["shape"], None
    if shape == "mesh":
        phi, grad = sampled.ufl(x, c)
    elif shape == "plane":
        normal = ufl.as_vector(_unit(spec["normal"]))
        (phi, grad), where = plane(x, c, normal), annulus(x, c, normal, spec["hole_radius"], spec["outer_radius"])
    elif shape == "sphere":
        phi, grad = sphere(x, c, spec["radius"])
    elif shape == "cylinder":
        phi, grad = cylinder(x, c, ufl.as_vector(_unit(spec["axis"])), spec["radius"])
    else:
        phi, grad = torus(x, c, ufl.as_vector(_unit(spec["axis"])), spec["radius"], spec["minor_radius"])
    sign = -1.0 if spec["side"] == "inside" else 1.0
    return sign * phi, sign * grad, where


def normal_force(d, penalty, smoothing):
    """``f(d)``, force per reference area (module docstring); ``smoothing`` a float."""
    if smoothing == 0.0:
        return conditional(gt(d, 0.0), penalty * d, 0.0)
    s = smoothing
    return conditional(gt(d, s), penalty * (d - s / 2), conditional(gt(d, 0.0), penalty * d ** 2 / (2 * s), 0.0))


def contact_energy(d, penalty, smoothing):
    """``psi(d) = int_0^d f``, energy per reference area: C^2 for ``smoothing > 0``."""
    if smoothing == 0.0:
        return conditional(gt(d, 0.0), penalty / 2 * d ** 2, 0.0)
    s = smoothing
    return conditional(gt(d, s), penalty * (d ** 2 / 2 - s * d / 2 + s ** 2 / 6),
                       conditional(gt(d, 0.0), penalty * d ** 3 / (6 * s), 0.0))


@dataclass
class Tool:
    """A rigid tool acting on the current mid-surface.

    ``penetration`` is ``d = offset - phi(x)`` (length, > 0 inside the tool);
    ``where`` the condition of a plane's extent (None: everywhere); ``direction``
    the unit vector along which the scene's series report the force (the plane's
    normal, the axis of the others, ``+z`` for a sphere)."""
    name: str
    penetration: object
    normal: object          # grad phi at x: the tool's outward unit normal
    where: object
    penalty: object         # force/length^3 (a Constant)
    smoothing: float        # length
    direction: np.ndarray
    offset: float
    slip: object = None             # Delta g_T (length), with friction
    friction: object = 0.0          # mu (a Constant, with friction)
    regularisation: object = 0.0    # delta (length; a Constant, with friction)
    drive: "ForceDrive | None" = None   # a tool moved by a prescribed force
    sampled: SampledDistance | None = None   # a mesh tool's distance data

    @classmethod
    def from_scene(cls, spec: dict, x, position, penalty, smoothing, history=None, friction=0.0, regularisation=0.0,
                   sampled=None):
        """The tool of scene table ``spec`` acting on ``x`` (the current position), with
        reference point ``position`` (a UFL 3-vector of ``t``), ``penalty`` and ``smoothing``;
        with ``spec["friction"] > 0``, ``history = (x_n, position_n)`` at the last converged
        step, the coefficient ``friction`` and the slip ``regularisation`` delta (length),
        Constants (or floats), so that neither the mesh nor ``mu`` recompiles the form.
        A ``mesh`` tool reads the distance data ``sampled`` (:class:`SampledDistance`)."""
        phi, normal, where = signed_distance(spec, x, position, sampled)
        direction = cls.direction_of(spec)
        slip = None
        if spec["friction"] > 0.0:
            x_n, position_n = history
            relative = (x - x_n) - (position - position_n)
            slip = relative - dot(relative, normal) * normal
        return cls(spec["name"], spec["offset"] - phi, normal, where, penalty, smoothing, direction, spec["offset"],
                   slip, friction, regularisation, sampled=sampled)

    @staticmethod
    def direction_of(spec: dict) -> np.ndarray:
        """The unit direction of scene tool ``spec``: its normal or axis, else ``+z``."""
        return _unit(spec.get("normal") or spec.get("axis") or (0.0, 0.0, 1.0))

    @property
    def traction(self):
        """The tool's force on the sheet per reference area: normal and friction."""
        normal = self.force_density * self.normal
        return normal if self.friction_traction is None else normal + self.friction_traction

    @property
    def friction_traction(self):
        """``t_T``, the tangential force per reference area on the sheet (None without friction)."""
        if self.slip is None:
            return None
        return -self.friction * self.force_density * self.slip / sqrt(dot(self.slip, self.slip)
                                                                        + self.regularisation ** 2)

    def refresh(self, nodes: bool = False) -> None:
        """A mesh tool's distance data at the present state, at the quadrature points and
        with ``nodes`` on the outputs' nodes (nothing for an analytic tool)."""
        if self.sampled is not None:
            self.sampled.refresh(nodes)

    def at_nodes(self, expression, degree: int):
        """``expression`` of this tool ready to interpolate into a degree-``degree``
        Lagrange space (a mesh tool's reads its data on the nodes)."""
        return expression if self.sampled is None else self.sampled.at_nodes(expression, degree)

    def _present(self, value):
        return value if self.where is None else conditional(self.where, value, 0.0)

    @property
    def force_density(self):
        """Normal contact force per reference area, ``f(d)`` (>= 0)."""
        return self._present(normal_force(self.penetration, self.penalty, self.smoothing))

    @property
    def energy_density(self):
        """``psi(d)``, per reference area."""
        return self._present(contact_energy(self.penetration, self.penalty, self.smoothing))

    @property
    def depth(self):
        """``max(d, 0)`` where the tool exists: the penetration to report (length)."""
        return self._present(ufl.max_value(self.penetration, 0.0))

    @property
    def in_contact(self):
        """1 where the sheet penetrates the tool (``d > 0``), else 0."""
        return self._present(conditional(gt(self.penetration, 0.0), 1.0, 0.0))


class ForceDrive:
    """A tool moved along its ``direction`` by ``shift`` (a Constant, length) so that
    the force it exerts on the sheet along that direction equals ``target(t)``
    (force; a blank holder pressing with a given force).  :meth:`correct` is one
    secant step on the shift, started from the stiffness ``penalty x contact area``;
    the solver repeats Newton and :meth:`correct` until the force matches
    (:meth:`solver.Newton._solve_at`)."""

    def __init__(self, target, shift):
        self.target, self.shift = target, shift
        self.force_form = self.area_form = None     # compiled by ShellProblem.compile
        self.penalty = None
        self._last = None

    def forms(self, tool, area_ratio, dx):
        """The UFL forms of the force along the direction and of the contact area
        (``area_ratio dx``, the reference area element)."""
        direction = ufl.as_vector(tool.direction)
        self.penalty = tool.penalty
        return dot(tool.traction, direction) * area_ratio * dx, tool.in_contact * area_ratio * dx

    def restart(self):
        """Forget the secant history (a new load step)."""
        self._last = None

    def correct(self, force: float, target: float, assemble) -> None:
        """Move the tool by one secant step towards ``target``; ``assemble(form)`` sums a
        compiled scalar form over the ranks."""
        s = float(self.shift.value)
        stiffness = None
        if self._last is not None and self._last[0] != s:
            stiffness = (force - self._last[1]) / (s - self._last[0])
        if stiffness is None or stiffness <= 0.0:
            area = assemble(self.area_form)
            if area <= 0.0:
                raise ValueError("the force-driven tool has lost contact: start it touching the sheet")
            stiffness = float(self.penalty.value) * area
        self._last = (s, force)
        self.shift.value = s + (target - force) / stiffness
