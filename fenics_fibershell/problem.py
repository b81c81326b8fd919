"""The discrete problem and its solution: forms per effect, PETSc SNES, load stepping.

A :class:`ShellProblem` holds the displacement space on the parameter mesh,
the load parameter ``t`` (0 to 1 along the load path), the energy effects and
the boundary conditions.  :meth:`ShellProblem.compile` JIT-compiles one
residual and one Jacobian form *per effect* (small kernels compile much faster
than one large one, and an effect that a scene does not name is never built).
:class:`LoadStepper` walks ``t`` from 0 to 1 with Newton (SNES) at each step
and halves the step on divergence.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from . import c1, compat, stability
from .kinematics import Kinematics

SNES_OPTIONS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",   # 'bt' stalled on shells (DOLFINX-0.5.2-FACTS.md)
    "snes_divergence_tolerance": -1,   # the default DTOL stops after one step
    # |F| has a round-off floor that grows with stiffness and mesh size: the step
    # test (|dx| < stol |x|) ends Newton there instead of an absolute |F| target.
    "snes_rtol": 1e-10, "snes_atol": 1e-12, "snes_stol": 1e-11, "snes_max_it": 25,
}

# The linear solver of each Newton iteration, by the scene's `solver.linear_solver`
# (docs/scaling.md has the measurements behind the choice).
LINEAR_SOLVERS = {
    # MUMPS LU: the default.  C0-IP Kirchhoff-Love Jacobians are fourth-order
    # operators with a membrane/bending stiffness ratio ~ (R/t)^2: algebraic
    # multigrid (GAMG, BoomerAMG) and ILU did not converge on them.
    # MUMPS keeps its default workspace relaxation ICNTL(14) = 20%: with 100% its
    # single allocation for 1e6 P3 dofs on one rank (29 GB) exceeded the 24 GiB.
    "direct": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"},
    # GMRES with overlapping additive Schwarz, one subdomain per rank, each
    # factorised by MUMPS on its own rank: no distributed factorisation.
    "iterative": {"ksp_type": "gmres", "ksp_gmres_restart": 100, "ksp_rtol": 1e-8, "ksp_max_it": 400,
                  "pc_type": "asm", "pc_asm_overlap": 4, "sub_ksp_type": "preonly", "sub_pc_type": "lu",
                  "sub_pc_factor_mat_solver_type": "mumps"},
}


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
    jit_per_form: dict = field(default_factory=dict)   # compile or cache lookup per effect (on its rank)
    jit_compiled: list = field(default_factory=list)   # effects not found in the JIT cache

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
    ``alpha`` the interior-penalty factor; ``consistent=False`` drops the
    consistency term (the inconsistent penalty-only baseline).  ``multipliers``
    scalar Lagrange-multiplier fields (degree - 1, continuous) join the
    displacement in a mixed space; they are ``self.q`` (e:constrainedW).
    """

    def __init__(self, mesh, facet_tags, edges: dict, X_map, degree=2, quadrature_degree=None,
                 alpha=None, consistent=True, multipliers: int = 0):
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
        else:
            self.u, self.v, self.q = self.state, self.test, []
        self.t = compat.constant(mesh, 0.0)
        self.xi = ufl.SpatialCoordinate(mesh)
        self.X = X_map(self.xi)
        # a Constant, so that a penalty sweep reuses the compiled forms
        self.alpha = compat.constant(mesh, 8.0 * degree ** 2 if alpha is None else alpha)
        self.consistent = consistent
        self.h = compat.cell_size(mesh)
        q = {"quadrature_degree": quadrature_degree or 2 * degree}
        self.dx = ufl.Measure("dx", domain=mesh, metadata=q)
        self.dS = ufl.Measure("dS", domain=mesh, metadata=q)
        self.ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags, metadata=q)
        self.kin: Kinematics | None = None
        self.effects, self.external = [], []
        self.slope_edges = []          # (edge, u_D, None) clamped or (edge, None, e) symmetric about e
        self.bcs, self._bc_updates = [], []
        self.reaction_dofs = {}        # (edge, component) -> local dofs
        self.moment_edges = {}         # edge -> compiled support (Nitsche) residual, see reaction_moment
        self.timings = Timings()

    # -- model ---------------------------------------------------------------
    def kinematics(self, directions, hessian_variable=False) -> Kinematics:
        """Kinematics of the state; ``hessian_variable`` makes ``x_,ab`` a UFL variable
        for effects without a closed-form double force (see :func:`c1.double_force`).
        The built-in effects all have one, and forms without variables keep a stable
        JIT signature."""
        self.kin = Kinematics(self.X, self.u, directions, hessian_variable=hessian_variable)
        return self.kin

    def add_effect(self, effect):
        self.effects.append(effect)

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

    def _slope_edge_residual(self, effect, edge, u_D, plane_normal):
        if plane_normal is None:
            return c1.clamped_edge(effect, self.kin, self.u, self.v, u_D, self.alpha, self.consistent,
                                   self.ds(edge.tag), self.h)
        return c1.symmetry_edge(effect, self.kin, self.v, plane_normal, self.alpha, self.consistent,
                                self.ds(edge.tag), self.h)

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
    def effect_residual(self, effect):
        """Residual 1-form of one effect: cell part plus, if it sees ``x_,ab``, its edge terms."""
        kin = self.kin
        form = ufl.derivative(effect.W * kin.reference.area_ratio * self.dx, self.state, self.test)
        if effect.second_order:
            form += c1.interior_edges(effect, kin, self.u, self.v, self.alpha, self.consistent,
                                      self.dS, self.h)
            for slope_edge in self.slope_edges:
                form += self._slope_edge_residual(effect, *slope_edge)
        return form

    def compile(self, jit_params=None):
        """Compile residual and Jacobian forms, one pair per effect (and loads).

        All forms are first compiled into the JIT cache, under MPI shared out
        over the ranks (:func:`compat.fill_jit_cache`); then every rank loads them."""
        pairs = [(e.name, self.effect_residual(e)) for e in self.effects]
        if self.external:
            pairs.append(("loads", -sum(self.external)))
        named = [(name, compat.expand(F), compat.expand(ufl.derivative(F, self.state, self.trial)))
                 for name, F in pairs]       # (effect, residual, Jacobian or None for dead loads)
        supports = [(f"reaction moment {edge}", support, None) for edge, support in self._reaction_supports()]
        forms = [(name, f) for name, F, J in named + supports for f in (F, J) if f is not None]
        start = time.perf_counter()
        filled = compat.fill_jit_cache([f for _, f in forms], self.mesh.comm, jit_params)
        for (name, _), (seconds, compiled) in zip(forms, filled):
            self.timings.jit_per_form[name] = self.timings.jit_per_form.get(name, 0.0) + seconds
            if compiled and name not in self.timings.jit_compiled:
                self.timings.jit_compiled.append(name)
        load = time.perf_counter()
        self.timings.jit_fill = load - start
        self.residual_forms = [compat.compile_expanded(F, jit_params) for _, F, _ in named]
        self.jacobian_forms = [compat.compile_expanded(J, jit_params) for _, _, J in named if J is not None]
        if self.moment_edges:
            self._compile_reaction_moments(supports, jit_params)
        self.timings.jit_load = time.perf_counter() - load
        self.timings.jit = time.perf_counter() - start
        # Interior-facet forms have the widest sparsity: cell and boundary couplings are inside it.
        widest = next((J for J in self.jacobian_forms if compat.has_interior_facet_integrals(J)),
                      self.jacobian_forms[0])
        self.A = compat.create_matrix(widest)
        self.b = compat.create_vector(self.residual_forms[0])

    @property
    def num_dofs(self) -> int:
        """Global number of unknowns (displacement and multipliers)."""
        index_map = self.W.dofmap.index_map
        return index_map.size_global * self.W.dofmap.index_map_bs

    @property
    def num_multiplier_dofs(self) -> int:
        """Global number of Lagrange-multiplier unknowns."""
        return sum(compat.num_subspace_dofs(self.W, k + 1) for k in range(len(self.q)))

    def stability(self):
        """Inertia of the tangent at the current state (:mod:`stability`)."""
        compat.assemble_matrix_into(self.A, self.jacobian_forms, self.bcs)
        return stability.tangent_inertia(self.A, self.num_multiplier_dofs, self.mesh.comm)

    def displacement(self):
        """The displacement as a Function of its own space (for output)."""
        return compat.collapse_sub(self.state, 0) if self.q else self.state

    # -- SNES callbacks ----------------------------------------------------------
    def _F(self, snes, x, b):
        start = time.perf_counter()
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        compat.assign_vector(self.state, x)
        compat.assemble_vector_into(b, self.residual_forms)
        compat.set_bc_residual(b, self.bcs, x)
        self.timings.assembly += time.perf_counter() - start

    def _J(self, snes, x, A, P):
        start = time.perf_counter()
        compat.assemble_matrix_into(A, self.jacobian_forms, self.bcs)
        self.timings.assembly += time.perf_counter() - start

    def reactions(self):
        """Resultant internal force on each constrained (edge, component), from the
        assembled residual without boundary conditions (sum of nodal forces)."""
        compat.assemble_vector_into(self.b, self.residual_forms)
        owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        values = self.b.array_r
        out = {}
        for key, dofs in self.reaction_dofs.items():
            local = float(values[dofs[dofs < owned]].sum())
            out[key] = self.mesh.comm.allreduce(local, op=MPI.SUM)
        return out


    # -- reaction moments ------------------------------------------------------------
    def track_reaction_moment(self, edge: str):
        """Ask for :meth:`reaction_moment` on ``edge`` (before :meth:`compile`)."""
        self.edge(edge)
        self.moment_edges[edge] = None

    def _reaction_supports(self):
        """``(edge, Nitsche residual or None)``: the weak slope constraint of each tracked edge."""
        out = []
        for edge in self.moment_edges:
            support = [self._slope_edge_residual(e, *slope_edge)
                       for slope_edge in self.slope_edges if slope_edge[0].name == edge
                       for e in self.effects if e.second_order]
            out.append((edge, compat.expand(sum(support)) if support else None))
        return out

    def _compile_reaction_moments(self, supports, jit_params):
        self._axis = compat.constant(self.mesh, (0.0, 0.0, 1.0))
        self._point = compat.constant(self.mesh, (0.0, 0.0, 0.0))
        rotation = ufl.cross(self._axis, self.X + self.u - self._point)
        # for a mixed space, the rotation lives on the collapsed displacement space
        space, self._rotation_map = self.U.collapse() if self.q else (self.W, None)
        self._rotation = compat.function(space)
        self._rotation_expr = compat.interpolation_expression(rotation, self._rotation.function_space)
        for (_, support, _), edge in zip(supports, self.moment_edges):
            edge_dofs, layer_dofs = compat.edge_and_layer_dofs(self.U, self.facet_tags, self.edge(edge).tag)
            self.moment_edges[edge] = (compat.compile_expanded(support, jit_params),
                                       edge_dofs, layer_dofs)

    def reaction_moment(self, edge: str, axis, point) -> float:
        """Moment (force x length) about the line through ``point`` along the unit
        ``axis`` (current configuration) that the supports of ``edge`` exert on the shell.

        It is the virtual work of the support actions on the virtual rotation
        ``v = axis x (x - point)``, read off the assembled residual: the nodal
        reactions of the edge's prescribed dofs plus its weak (Nitsche) slope
        constraint, ``sum_E R_i v_i - N_E(v)`` (nodes shared with another
        constrained edge count for this one).
        """
        support, edge_dofs, layer_dofs = self.moment_edges[edge]
        self._axis.value[:] = np.asarray(axis, float) / np.linalg.norm(axis)
        self._point.value[:] = point
        compat.interpolate_expression(self._rotation, self._rotation_expr)
        rotation = np.zeros_like(self.state.x.array)
        if self._rotation_map is None:
            rotation[:] = self._rotation.x.array
        else:
            rotation[np.asarray(self._rotation_map)] = self._rotation.x.array
        v_edge, v_layer = np.zeros_like(rotation), np.zeros_like(rotation)
        v_edge[edge_dofs], v_layer[layer_dofs] = rotation[edge_dofs], rotation[layer_dofs]
        compat.assemble_vector_into(self.b, self.residual_forms)
        owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        moment = compat.owned_dot(self.mesh.comm, self.b.array_r, v_edge, owned)
        if support is not None:
            nitsche = compat.create_vector(support)
            compat.assemble_vector_into(nitsche, [support])
            moment -= compat.owned_dot(self.mesh.comm, nitsche.array_r, v_layer, owned)
            nitsche.destroy()
        return moment


class StepFailed(RuntimeError):
    """Newton did not converge and step cutting ran out of tries."""


class LoadStepper:
    """Newton (PETSc SNES) along the load path ``t: 0 -> 1``.

    ``steps`` equal steps are tried; a diverged step is retried with half the
    increment, at most ``max_cuts`` times in a row and never below
    ``1/steps / 2^max_cuts``, and the increment doubles
    again (up to ``1/steps``) after a step that took at most ``easy_iterations``.
    Each step starts from the tangent predictor (the linearised response to
    the load and boundary-value increment, solved at the last converged state)
    or from the secant extrapolation of the last two states, whichever has the
    smaller residual.  Setting only the new boundary values and starting from
    the last state would strain the first cell layer by the whole increment; on
    fine meshes that start can fold the sheet over (a spurious but stable
    equilibrium, since ``J`` is orientation-blind).  ``linear=True`` solves the
    geometrically linear problem: the tangent predictor from the reference
    state to ``t = 1`` is the answer (one linear solve, no Newton).
    ``linear_solver`` names one of :data:`LINEAR_SOLVERS`; ``options`` are PETSc
    options over :data:`SNES_OPTIONS` and it, passed through under the prefix
    ``fibershell_<id>_``.
    """

    def __init__(self, problem: ShellProblem, steps=1, max_cuts=6, options=None, log=print,
                 easy_iterations=5, linear_solver="direct", linear=False):
        self.problem, self.steps, self.max_cuts, self.log = problem, steps, max_cuts, log
        self.linear = linear
        self.easy_iterations = easy_iterations
        self.min_step = 1.0 / steps / 2 ** max_cuts
        comm = problem.mesh.comm
        self.snes = PETSc.SNES().create(comm)
        prefix = f"fibershell_{id(self)}_"
        self.snes.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        self._options = [prefix + key for key in {**SNES_OPTIONS, **LINEAR_SOLVERS[linear_solver], **(options or {})}]
        for key, value in {**SNES_OPTIONS, **LINEAR_SOLVERS[linear_solver], **(options or {})}.items():
            opts[prefix + key] = value
        self.snes.setFromOptions()
        self.iterative = self.snes.getKSP().getType() != PETSc.KSP.Type.PREONLY
        self.snes.setFunction(problem._F, problem.b)
        self.snes.setJacobian(problem._J, problem.A)
        self.x = compat.petsc_vector(problem.state).copy()
        self.history = []   # one dict per converged step

    def close(self):
        """Remove this stepper's PETSc options and destroy its SNES.  The options
        table is global and holds 512 entries: left behind, the options of
        finished runs fill it, and a later stepper whose ``id`` Python reuses
        would inherit them."""
        opts = PETSc.Options()
        for key in self._options:
            opts.delValue(key)
        self._options = []
        self.snes.destroy()

    def _residual_norm(self, t, state) -> float:
        """|F| at load ``t`` and ``state`` (boundary values imposed)."""
        p = self.problem
        p.t.value = t
        p.update_boundary_values()
        trial = state.copy()
        compat.set_bc_values(trial, p.bcs)
        p._F(self.snes, trial, p.b)
        norm = p.b.norm()
        trial.destroy()
        return norm

    def _tangent_guess(self, t_saved, t, saved, guess):
        """``guess = saved + dx`` with ``K dx = -F(saved; t) - K (g(t) - saved)`` and the
        tangent ``K`` at the converged state ``saved`` and its load ``t_saved``."""
        p = self.problem
        p.t.value = t_saved
        # a copied PETSc vector holds its owned entries only: the lifting reads ghosts too
        saved.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        compat.assign_vector(p.state, saved)
        start = time.perf_counter()
        compat.assemble_matrix_into(p.A, p.jacobian_forms, p.bcs)
        p.t.value = t
        p.update_boundary_values()
        compat.assemble_predictor_rhs(p.b, p.residual_forms, p.jacobian_forms, p.bcs, saved)
        p.timings.assembly += time.perf_counter() - start
        start = time.perf_counter()
        ksp = self.snes.getKSP()
        ksp.setOperators(p.A)
        ksp.solve(p.b, guess)
        p.timings.solve += time.perf_counter() - start
        guess.axpy(1.0, saved)
        guess.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def _solve_at(self, t, guess) -> tuple[bool, int, int]:
        """Newton at load ``t`` from ``guess``: (converged, Newton iterations, Krylov iterations)."""
        p = self.problem
        p.t.value = t
        p.update_boundary_values()
        guess.copy(self.x)
        compat.set_bc_values(self.x, p.bcs)
        start, assembly_before = time.perf_counter(), p.timings.assembly
        self.snes.solve(None, self.x)
        # the linear solves: SNES time less the assembly done in its callbacks
        p.timings.solve += time.perf_counter() - start - (p.timings.assembly - assembly_before)
        reason, its = self.snes.getConvergedReason(), self.snes.getIterationNumber()
        finite = np.isfinite(self.snes.getFunctionNorm())
        ok = reason > 0 and finite
        if ok:
            compat.assign_vector(p.state, self.x)
        return ok, its, self.snes.getLinearSolveIterations()

    def run(self, on_step=None):
        """Walk the load path; ``on_step(t)`` is called after every converged step.

        Raises :class:`StepFailed` (the last converged state stays in ``u``)."""
        p = self.problem
        t, dt, cuts = 0.0, 1.0 / self.steps, 0
        saved = compat.petsc_vector(p.state).copy()
        previous, t_previous = None, None     # the converged state before `saved`
        guess = saved.duplicate()
        while t < 1.0 - 1e-12:
            target = min(1.0, t + dt)
            # Predictors: the tangent one, and the secant extrapolation of the last two
            # converged states, or the last state itself (large rotations: a straight
            # extrapolation of u leaves the circle); the one closest to equilibrium wins.
            self._tangent_guess(t, target, saved, guess)
            if self.linear:
                compat.assign_vector(p.state, guess)
                self.history.append({"t": 1.0, "newton_iterations": 1, "linear_iterations":
                                     self.snes.getKSP().getIterationNumber()})
                self.log("  geometrically linear: one linear solve from the reference state")
                if on_step is not None:
                    on_step(1.0)
                break
            if previous is not None:
                secant = saved.copy()
                secant.axpy((target - t) / (t - t_previous), saved - previous)
                candidates = [guess.copy(), saved.copy(), secant]
                norms = [self._residual_norm(target, c) for c in candidates]
                candidates[int(np.argmin(norms))].copy(guess)
                for c in candidates:
                    c.destroy()
            ok, its, linear_its = self._solve_at(target, guess)
            if not ok:
                compat.assign_vector(p.state, saved)   # the SNES callbacks wrote their iterates into it
                p.t.value = t
                cuts += 1
                # Bounded both ways: at most max_cuts halvings in a row, and never a
                # step below 1/steps / 2^max_cuts (tiny steps that "converge" at once
                # would otherwise let the cutting run on without end).
                if cuts > self.max_cuts or 0.5 * dt < self.min_step:
                    raise StepFailed(f"Newton diverged at t = {target:.6g} after {cuts - 1} step cuts "
                                     f"(step {dt:.3g}, smallest allowed {self.min_step:.3g}; last converged "
                                     f"t = {t:.6g}, SNES reason {self.snes.getConvergedReason()})")
                dt *= 0.5
                self.log(f"  step to t = {target:.6g} diverged ({its} its): cutting to dt = {dt:.4g}")
                continue
            if previous is None:
                previous = saved.duplicate()
            saved.copy(previous)
            t_previous, t, cuts = t, target, 0
            if its <= self.easy_iterations:     # grow a cut step back towards 1/steps
                dt = min(2 * dt, 1.0 / self.steps)
            compat.petsc_vector(p.state).copy(saved)
            self.history.append({"t": t, "newton_iterations": its, "linear_iterations": linear_its})
            krylov = f"{linear_its} Krylov iterations, " if self.iterative else ""
            self.log(f"  t = {t:.6g}: converged in {its} Newton iterations "
                     f"({krylov}|F| = {self.snes.getFunctionNorm():.2e})")
            if on_step is not None:
                on_step(t)
        p.t.value = 1.0
        return self.history
