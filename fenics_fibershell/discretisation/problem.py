"""The discrete problem: spaces, forms per kernel group of effects, boundary conditions and loads.

A :class:`ShellProblem` holds the displacement space on the parameter mesh,
the load parameter ``t`` (0 to 1 along the load path), the energy effects and
the boundary conditions.  :meth:`ShellProblem.compile` JIT-compiles one
residual and one Jacobian form per *kernel group* of effects
(:meth:`ShellProblem.kernel_group`: effects that share their edge data are
summed, the rest keep kernels of their own, which compile much faster than one
large one), and an effect that a scene does not name is never built.
Solving it is :mod:`fenics_fibershell.solvers.solver`'s business.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import ufl

from fenics_fibershell.discretisation import c1, jit
from fenics_fibershell import compat
from fenics_fibershell.solvers import mip, stability
from fenics_fibershell.theory.kinematics import Kinematics
from fenics_fibershell.solvers.solver import PROXIMAL_FACTORS

@dataclass
class Edge:
    """A named boundary edge and its facet tag."""
    name: str
    tag: int


@dataclass
class Timings:
    """Wall-clock seconds.  ``jit`` = filling the JIT cache (``jit_fill``, which
    compiles what is missing) + loading the forms (``jit_load``)."""
    mesh: float = 0.0
    jit: float = 0.0
    jit_fill: float = 0.0
    jit_load: float = 0.0
    assembly: float = 0.0
    solve: float = 0.0
    tool_distance: float = 0.0     # the mesh tools' distance queries (part of `assembly`)
    jit_per_form: dict = field(default_factory=dict)   # compile or cache lookup per form (on its rank)
    jit_compiled: list = field(default_factory=list)   # forms not found in the JIT cache

    @property
    def jit_cold(self) -> float:
        """Seconds spent compiling (the cache fill, if it compiled anything)."""
        return self.jit_fill if self.jit_compiled else 0.0

    @property
    def jit_warm(self) -> float:
        """Seconds spent on the JIT without compiling."""
        return self.jit - self.jit_cold


class ShellProblem:
    """Kirchhoff–Love shell over a parameter mesh.

    ``X_map(xi)`` is the reference map; ``degree`` the Lagrange degree (>= 2);
    ``quadrature_degree`` that of every effect, or None for each effect's own
    (:meth:`quadrature_degree_of`); ``alpha`` the interior-penalty factor;
    ``interior_penalty`` the edge-term variant (a key of :data:`c1.VARIANTS`, or
    ``"auto"``: :meth:`variant`).  ``multipliers`` are the elements ``(family,
    degree)`` of scalar Lagrange-multiplier fields that join the displacement in a
    mixed space; they are ``self.q`` (e:constrainedW).
    """

    def __init__(self, mesh, facet_tags, edges: dict, X_map, degree=2, quadrature_degree=None,
                 alpha=None, interior_penalty="auto", multipliers=()):
        if degree < 2:
            raise ValueError("degree must be >= 2: Kirchhoff-Love kinematics need second derivatives")
        self.mesh, self.facet_tags, self.degree = mesh, facet_tags, degree
        self.edges = {name: Edge(name, tag) for name, tag in edges.items()}
        # `state` holds every unknown; `u`, `v` are its displacement part and test
        # function (the whole of it unless there are multipliers).
        self.W = compat.shell_space(mesh, degree, multipliers)
        self.U = self.W.sub(0) if multipliers else self.W
        self.state = compat.function(self.W, "state")
        self.test, self.trial = ufl.TestFunction(self.W), ufl.TrialFunction(self.W)
        if multipliers:
            parts, tests = ufl.split(self.state), ufl.split(self.test)
            self.u, self.v, self.q = parts[0], tests[0], list(parts[1:])
            # the arguments of the effects that do not see the multipliers (on_displacement)
            zeros = [0.0] * len(multipliers)
            self._on_displacement = {
                argument: ufl.as_vector([w[i] for i in range(3)] + zeros)
                for argument, w in ((self.test, ufl.TestFunction(self.U)), (self.trial, ufl.TrialFunction(self.U)))}
        else:
            self.u, self.v, self.q = self.state, self.test, []
        self.anchor = None             # the proximal multipliers' anchor state, made on demand
        self.anchor_follows = False    # assembly moves the anchor to the state (solver._set_state)
        self.proximal_factor = compat.constant(mesh, PROXIMAL_FACTORS[0])   # the solver sets it per solve
        self.t = compat.constant(mesh, 0.0)
        self.xi = ufl.SpatialCoordinate(mesh)
        self.X = X_map(self.xi)
        # a Constant, so that a penalty sweep reuses the compiled forms
        self.alpha = compat.constant(mesh, 8.0 * degree ** 2 if alpha is None else alpha)
        if interior_penalty != "auto" and interior_penalty not in c1.VARIANTS:
            raise ValueError(f"interior_penalty must be 'auto' or one of {', '.join(c1.VARIANTS)}")
        self.interior_penalty = interior_penalty
        self.h = c1.cell_height(mesh)
        # linearisation states of the symmetrising terms (c1.VARIANTS), made on demand
        self._linearisation = {}
        # a scene's degree holds for every effect; None: per effect (quadrature_degree_of)
        self.scene_quadrature_degree = quadrature_degree
        self.quadrature_degree = quadrature_degree or 2 * degree
        q = {"quadrature_degree": self.quadrature_degree}
        self.dx = ufl.Measure("dx", domain=mesh, metadata=q)
        self.dS = ufl.Measure("dS", domain=mesh, metadata=q)
        self.ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags, metadata=q)
        self.kin: Kinematics | None = None
        self.effects, self.external = [], []
        self.tools = []                # rigid tools (contact.Tool): forms of their own, after the effects
        self._history = None           # (last converged state, its t) for friction
        self.slope_edges = []          # (edge, u_D, None) clamped or (edge, None, e) symmetric about e
        self.bcs, self._bc_updates = [], []
        self.reaction_dofs = {}        # (edge, component) -> local dofs
        self.timings = Timings()
        self.strain_points = None      # mip.StrainPoints with the MIP Newton (use_mip)

    # -- model ---------------------------------------------------------------
    def kinematics(self, directions, hessian_variable=False) -> Kinematics:
        """Kinematics of the state; ``hessian_variable`` makes ``x_,ab`` a UFL variable
        for effects without a closed-form double force (see :func:`c1.double_force`).
        The built-in effects all have one, and forms without variables keep a stable
        JIT signature."""
        self.kin = Kinematics(self.X, self.u, directions, hessian_variable=hessian_variable)
        return self.kin

    def multiplier_anchor(self, k: int):
        """The anchor ``qbar`` of multiplier ``k`` for a proximal augmented Lagrangian
        (:func:`energy.inextensibility_multiplier`): a copy of the state, which the
        load stepper moves with it (:meth:`solver.LoadStepper._solve_at`)."""
        if self.anchor is None:
            self.anchor = compat.function(self.W, "multiplier_anchor")
        return ufl.split(self.anchor)[k + 1]

    def use_mip(self):
        """Newton with the strains held at the quadrature points (:mod:`mip`): the
        effects' cell tangents become (a) of ``mip.py``.  Call after the effects are
        added and before :meth:`compile`."""
        self.strain_points = mip.StrainPoints(self)

    def add_effect(self, effect):
        self.effects.append(effect)

    def add_tool(self, tool):
        """A rigid tool (:class:`contact.Tool`): its contact energy joins the total
        potential as a residual and Jacobian form of its own."""
        self.tools.append(tool)

    def refresh_tools(self) -> None:
        """The mesh tools' distance data at the present state (:class:`contact.SampledDistance`)."""
        start = time.perf_counter()
        for tool in self.tools:
            tool.refresh()
        self.timings.tool_distance += time.perf_counter() - start

    @property
    def driven_tools(self) -> list:
        """The tools moved by a prescribed force (:class:`contact.ForceDrive`)."""
        return [tool for tool in self.tools if tool.drive is not None]

    def contact_residual(self, tool):
        """``d Pi_c[v]``, ``Pi_c = int psi(d) dA_0`` of one tool, less the virtual work of
        its friction traction (:attr:`contact.Tool.friction_traction`)."""
        sqrtA = self.kin.reference.area_ratio
        form = ufl.derivative(tool.energy_density * sqrtA * self.dx, self.state, self.test)
        if tool.friction_traction is not None:
            form -= ufl.dot(tool.friction_traction, self.v) * sqrtA * self.dx
        return form

    def slip_history(self):
        """``(x_n, t_n)``: the position at the last converged step and its load parameter,
        made on demand for friction; :meth:`keep_history` moves them."""
        if self._history is None:
            self._history = (compat.function(self.W, "last_converged"), compat.constant(self.mesh, 0.0))
        state, t = self._history
        u_n = ufl.split(state)[0] if self.q else state
        return self.X + u_n, t

    def keep_history(self, t):
        """After a converged step at ``t``: it becomes the slip history."""
        if self._history is not None:
            compat.assign_vector(self._history[0], compat.petsc_vector(self.state))
            self._history[1].value = t

    def mean_cell_size(self) -> float:
        """``sqrt(2 |reference area| / cells)``: the mean side of the triangles (length)."""
        area = compat.assemble_scalar(ufl.as_ufl(self.kin.reference.area_ratio) * self.dx)
        cells = self.mesh.comm.allreduce(compat.num_local_cells(self.mesh))
        return float(np.sqrt(2 * area / cells))

    def edge(self, name) -> Edge:
        return self.edges[name]

    def reference_edge_length(self):
        """``ds_0 / ds``: reference length per parameter length along an edge."""
        nu = ufl.FacetNormal(self.mesh)
        tangent = ufl.as_vector((-nu[1], nu[0]))
        A = self.kin.reference.a_ab
        return ufl.sqrt(ufl.dot(tangent, A * tangent))

    # -- boundary conditions -------------------------------------------------
    def prescribe(self, edge: str, component: int, value_expr):
        """``u_component = value_expr`` on ``edge`` (UFL scalar of ``xi`` and ``t``)."""
        e = self.edge(edge)
        dofs, W = compat.component_dofs(self.U, component, self.facet_tags, e.tag)
        g = compat.function(W)
        self.bcs.append(compat.dirichlet_bc(self.U, component, dofs, g))
        value_expr = ufl.as_ufl(value_expr)
        if value_expr.ufl_domain() is None:          # a plain number: set once
            compat.fill(g, float(value_expr))
        else:
            self._bc_updates.append((g, compat.interpolation_expression(value_expr, W)))
        self.reaction_dofs[(edge, component)] = dofs[0]

    def fix_component_everywhere(self, component: int):
        """``u_component = 0`` at every node: in-plane (membrane) problems with ``u_3 = 0``."""
        dofs, W = compat.all_component_dofs(self.U, component)
        self.bcs.append(compat.dirichlet_bc(self.U, component, dofs, compat.function(W)))

    def clamp(self, edge: str, u_D):
        """Clamped edge: ``u = u_D`` (a UFL 3-vector of ``xi`` and ``t``) and the
        normal slope of ``u_D`` imposed weakly (Nitsche) for every second-order effect."""
        for k in range(3):
            self.prescribe(edge, k, u_D[k])
        self.slope_edges.append((self.edge(edge), u_D, None))

    def symmetry(self, edge: str, component: int):
        """Edge in the symmetry plane normal to ``e_component``: ``u_component = 0``,
        and the slope across the edge stays along ``e_component`` for every
        director an effect resists (``n`` and the fibres' ``c_i``; :func:`c1.symmetry_edge`)."""
        self.prescribe(edge, component, ufl.as_ufl(0.0))
        self.slope_edges.append((self.edge(edge), None, ufl.unit_vector(component, 3)))

    def support_residual(self, edge: str):
        """The weak (Nitsche) slope constraint of ``edge`` over every second-order
        effect (expanded), or None if it has none: part of its support actions."""
        parts = [self._slope_edge_residual(e, *slope_edge) for slope_edge in self.slope_edges
                 if slope_edge[0].name == edge for e in self.effects if e.second_order]
        return self._unlag(sum(parts)) if parts else None

    def _slope_edge_residual(self, effect, edge, u_D, plane_normal):
        ip, ds = self.edge_terms(effect), self.ds(edge.tag, degree=self.quadrature_degree_of(effect))
        if plane_normal is None:
            return c1.clamped_edge(effect, self.kin, self.u, self.v, u_D, ip, ds)
        return c1.symmetry_edge(effect, self.kin, self.v, plane_normal, ip, ds)

    # -- interior penalty ----------------------------------------------------
    def variant(self, effect) -> str:
        """The edge-term variant of ``effect`` (a key of :data:`c1.VARIANTS`); ``auto``
        means the effect's own default, ``Effect.interior_penalty``."""
        return effect.interior_penalty if self.interior_penalty == "auto" else self.interior_penalty

    def edge_terms(self, effect) -> c1.InteriorPenalty:
        """The interior-penalty settings of ``effect``, with the tangent ``dP[v]``
        of its symmetrising term at the variant's linearisation state: the state
        itself (``symmetric``), zero (``reference``) or, for ``lagged``, a stand-in
        for the state that the Jacobian does not differentiate and that
        :meth:`compile` then replaces by the state in both forms."""
        variant = self.variant(effect)

        def tangent(P):
            dP = ufl.derivative(P, self.state, self.test)
            if variant == "symmetric":
                return dP
            if variant not in self._linearisation:
                self._linearisation[variant] = compat.function(self.W, f"{variant}_state")
            return ufl.replace(dP, {self.state: self._linearisation[variant]})
        return c1.InteriorPenalty(variant, self.alpha, self.h, tangent)

    def _unlag(self, form):
        """``form`` with the ``lagged`` stand-in replaced by the state (expanded)."""
        expanded, lagged = compat.expand(form), self._linearisation.get("lagged")
        return expanded if expanded is None or lagged is None else ufl.replace(expanded, {lagged: self.state})

    def update_boundary_values(self):
        for g, expr in self._bc_updates:
            compat.interpolate_expression(g, expr)

    # -- loads: external virtual work G_ext (e:Giie) -----------------------------
    def traction(self, edge: str, T):
        """Dead edge traction ``T`` (3-vector, force per reference length)."""
        self.external.append(ufl.dot(T, self.v) * self.reference_edge_length() * self.ds(self.edge(edge).tag))

    def edge_moment(self, edge: str, M, director):
        """Edge moment ``M`` (force x length per reference length) on ``director``
        (``kin.current.n`` out of plane, ``fibre.c`` in plane): work ``-M nu . d(director)``,
        with ``nu`` the current outward in-plane edge normal.  Positive ``M`` with the
        normal director bends the sheet towards ``+n``."""
        nu = ufl.FacetNormal(self.mesh)
        nu_cur = self.kin.current.a_con * nu
        nu_cur = nu_cur / ufl.sqrt(ufl.dot(nu_cur, nu_cur))
        d_director = ufl.derivative(director, self.state, self.test)
        self.external.append(-M * ufl.dot(nu_cur, d_director) * self.reference_edge_length()
                             * self.ds(self.edge(edge).tag))

    def pressure(self, p):
        """Follower pressure ``p`` along ``+n`` (force per current area)."""
        a = self.kin.current.a_cov
        self.external.append(p * ufl.dot(ufl.cross(a[:, 0], a[:, 1]), self.v) * self.dx)

    def body_force(self, f):
        """Dead body force ``f`` (3-vector, force per reference area)."""
        self.external.append(ufl.dot(f, self.v) * self.kin.reference.area_ratio * self.dx)

    # -- forms ---------------------------------------------------------------
    def quadrature_degree_of(self, effect) -> int:
        """Quadrature degree of ``effect``'s cell and edge integrals: its own if it
        sets one, else the scene's, else ``2(p - 1)`` for the effects marked
        ``reduced_quadrature`` (the fibre bending terms) and ``2p`` for the rest."""
        if effect.quadrature_degree is not None:
            return effect.quadrature_degree
        if self.scene_quadrature_degree is not None:
            return self.scene_quadrature_degree
        return 2 * (self.degree - 1) if effect.reduced_quadrature else 2 * self.degree

    def effect_residual(self, effect):
        """Residual 1-form of one effect: cell part plus, if it sees ``x_,ab``, its edge terms."""
        kin = self.kin
        degree = self.quadrature_degree_of(effect)
        form = ufl.derivative(effect.W * kin.reference.area_ratio * self.dx(degree=degree), self.state, self.test)
        if effect.second_order:
            form += c1.interior_edges(effect, kin, self.u, self.v, self.edge_terms(effect), self.dS(degree=degree))
            for slope_edge in self.slope_edges:
                form += self._slope_edge_residual(effect, *slope_edge)
        return form

    def named_forms(self) -> list:
        """``(name, residual, Jacobian or None for dead loads)`` of every effect, tool
        and the loads, as expanded UFL forms (:meth:`grouped_forms` sums the effects'
        by kernel group for :meth:`compile`)."""
        # internal forces first; the tools' contact forces and the loads are the
        # external side (`load_forms`: dynamics counts their work)
        pairs = [(e.name, self.effect_residual(e)) for e in self.effects]
        pairs += [(f"contact[{tool.name}]", self.contact_residual(tool)) for tool in self.tools]
        if self.external:
            pairs.append(("loads", -sum(self.external)))
        # the Jacobian is taken before the lagged stand-in becomes the state (c1.VARIANTS)
        forms = [(name, self._unlag(F), self._unlag(ufl.derivative(F, self.state, self.trial)))
                 for name, F in pairs]
        if self.strain_points is not None:
            forms[:len(self.effects)] = [(name, F, self.strain_points.tangent_of(effect, J))
                                         for effect, (name, F, J) in zip(self.effects, forms)]
        if self.q:
            forms[:len(self.effects)] = [(name, *self.on_displacement(F, J)) if not self.sees_multipliers(effect)
                                         else (name, F, J) for effect, (name, F, J) in zip(self.effects, forms)]
        return forms

    def kernel_group(self, effect) -> tuple:
        """Effects with equal keys are summed into one residual and one Jacobian form:
        one kernel per integral type and one insertion pass for all of them.  The key:
        the quadrature degree, the edge-term variant, the arguments (whole space or
        displacement, :meth:`on_displacement`) and the directors the effect resists.
        Effects on the same director (out-of-plane bending and torsion of every family
        resist ``n``) share their jumps and the director's derivatives; on different
        directors (two families' in-plane bending, ``c_1`` and ``c_2``) the forms stay
        apart, each family's differing only in constants, so that they share one
        compiled kernel: merged, they would compile twice as long (docs/cost.md, change 7)."""
        return (self.quadrature_degree_of(effect), self.variant(effect) if effect.second_order else None,
                tuple(id(term.director) for term in effect.penalties), bool(self.q) and self.sees_multipliers(effect))

    def grouped_forms(self) -> list:
        """``(name, residual, Jacobian or None)`` of the forms :meth:`compile` compiles:
        the effects' forms of :meth:`named_forms` summed by :meth:`kernel_group` (in
        the order of each group's first effect, named ``a + b + ...``), then the
        tools' and the loads'."""
        named = self.named_forms()
        groups = {}
        for effect, form in zip(self.effects, named):
            groups.setdefault(self.kernel_group(effect), []).append(form)
        merged = [(" + ".join(name for name, _, _ in members), sum(F for _, F, _ in members),
                   sum(J for _, _, J in members)) for members in groups.values()]
        return merged + named[len(self.effects):]

    def sees_multipliers(self, effect) -> bool:
        """Whether ``effect``'s energy involves a multiplier field (a component of
        the state past the displacement's three, or one it cannot tell)."""
        for node in ufl.corealg.traversal.unique_pre_traversal(effect.W):
            if isinstance(node, ufl.classes.Indexed) and node.ufl_operands[0] == self.state:
                index = node.ufl_operands[1][0]
                if not isinstance(index, ufl.classes.FixedIndex) or int(index) >= 3:
                    return True
        return False

    def on_displacement(self, F, J) -> tuple:
        """Residual and Jacobian of an effect that does not see the multipliers, with
        their arguments on the displacement subspace: the same values in the
        displacement's rows and columns, element matrices without the multipliers'
        zero blocks (a facet pair's 36 x 36 instead of 48 x 48 with two P1 fields),
        which insert faster (docs/cost.md, change 4)."""
        return tuple(compat.expand(ufl.replace(f, self._on_displacement)) for f in (F, J))

    def compile(self, jit_params=None, extra=()) -> dict:
        """Compile residual and Jacobian forms, one pair per kernel group of effects
        (:meth:`grouped_forms`), tool and the loads.

        All forms are first compiled into the JIT cache, under MPI shared out
        over the ranks (:func:`jit.fill_cache`); then every rank loads them.
        ``extra`` are ``(name, expanded form or None)`` of other forms to share
        the fill (the outputs'); returns them compiled, by name."""
        named = self.grouped_forms()
        forms = [(name, f) for name, F, J in named for f in (F, J) if f is not None]
        forms += [(name, f) for name, f in extra if f is not None]
        start = time.perf_counter()
        filled = jit.fill_cache([f for _, f in forms], self.mesh.comm, jit_params)
        for (name, _), (seconds, compiled) in zip(forms, filled):
            self.timings.jit_per_form[name] = self.timings.jit_per_form.get(name, 0.0) + seconds
            if compiled and name not in self.timings.jit_compiled:
                self.timings.jit_compiled.append(name)
        load = time.perf_counter()
        self.timings.jit_fill = load - start
        self.residual_forms = [compat.compile_expanded(F, jit_params) for _, F, _ in named]
        # the internal forces (one form per kernel group) and the tools' and loads' residuals, -f_ext
        internal = len(named) - len(self.tools) - bool(self.external)
        self.internal_forms = self.residual_forms[:internal]
        self.load_forms = self.residual_forms[internal:]
        self.jacobian_forms = [compat.compile_expanded(J, jit_params) for _, _, J in named if J is not None]
        for tool in self.driven_tools:
            tool.drive.force_form, tool.drive.area_form = (
                compat.compile_form(f, jit_params) for f in tool.drive.forms(tool, self.kin.reference.area_ratio, self.dx))
        compiled = {name: compat.compile_expanded(f, jit_params) for name, f in extra}
        if self.strain_points is not None:
            start_points = time.perf_counter()
            self.strain_points.compile()
            self.timings.jit_per_form["strain points"] = time.perf_counter() - start_points
        for tool in self.tools:
            if tool.sampled is not None:
                start_points = time.perf_counter()
                tool.sampled.compile()
                self.timings.jit_per_form[f"distance lookup[{tool.name}]"] = time.perf_counter() - start_points
        self.refresh_tools()
        self.timings.jit_load = time.perf_counter() - load
        self.timings.jit = time.perf_counter() - start
        self.A = compat.create_matrix(self._pattern_form(jit_params))
        self.b = compat.create_vector(self.residual_forms[0])
        return compiled

    def _pattern_form(self, jit_params):
        """A compiled bilinear form with the sparsity of the tangent: the first
        interior-facet Jacobian (cell and boundary couplings are inside it) if it is
        on the whole space, else a stand-in on the whole space with its couplings."""
        facets = [J for J in self.jacobian_forms if compat.has_interior_facet_integrals(J)]
        widest = (facets or self.jacobian_forms)[0]
        if compat.on_whole_space(widest):
            return widest
        return compat.compile_form(compat.coupling_form(self.W, interior_facets=bool(facets)), jit_params)

    @property
    def num_dofs(self) -> int:
        """Global number of unknowns (displacement and multipliers)."""
        return compat.num_global_dofs(self.W)

    @property
    def num_multiplier_dofs(self) -> int:
        """Global number of Lagrange-multiplier unknowns."""
        return sum(compat.num_subspace_dofs(self.W, k + 1) for k in range(len(self.q)))

    def stability(self):
        """Inertia of the tangent at the current state (:mod:`stability`)."""
        compat.assemble_matrix_into(self.A, self.jacobian_forms, self.bcs)
        return stability.tangent_inertia(self.A, self.num_multiplier_dofs, self.mesh.comm)

    def displacement(self):
        """A copy of the displacement, as a Function of its own space named
        ``displacement`` (for output: the name ParaView shows)."""
        u = compat.collapse_sub(self.state, 0) if self.q else self.state.copy()
        u.name = "displacement"
        return u
