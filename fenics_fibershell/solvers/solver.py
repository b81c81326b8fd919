"""Solving a :class:`~fenics_fibershell.discretisation.problem.ShellProblem`: assembly at a
state, linear solvers, Newton (PETSc SNES) and load stepping.

:func:`assemble_residual` and :func:`assemble_jacobian` evaluate the discrete
equations at a state, :class:`LinearSolver` solves with the production
settings of :data:`LINEAR_SOLVERS`, :func:`newton_iteration` is one Newton
iteration built from them (what the benchmarks time), and
:class:`LoadStepper` walks the load path with SNES, the tangent predictor and
step cutting.
"""
from __future__ import annotations

import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fenics_fibershell import compat

SNES_OPTIONS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",   # 'bt' stalled on shells (DOLFINX-0.5.2-FACTS.md)
    "snes_divergence_tolerance": -1,   # the default DTOL stops after one step
    # |F| has a round-off floor that grows with stiffness and mesh size: the step
    # test (|dx| < stol |x|) ends Newton there instead of an absolute |F| target.
    "snes_rtol": 1e-10, "snes_atol": 1e-12, "snes_stol": 1e-11, "snes_max_it": 25,
}

# The proximal step s of the multipliers (energy.inextensibility_multiplier), in
# units of the augmentation r, in the two Newton solves of a load step
# (Newton._solve_at).  The first keeps the tangent's multiplier block -1/(s r)
# far from singular while the iterates stretch fibres whose tension is not
# determined; the second, which starts at the first's solution, shrinks the
# multipliers' error by about 1/(1 + s r sigma^2 / k) per iteration, sigma the
# inf-sup constant of a multiplier mode and k the fibres' stiffness: slow for
# the weakly controlled modes of fine meshes unless s is large.
PROXIMAL_FACTORS = (30.0, 1e3)
# The second solve keeps the tangent (and its factorisation) of its first
# iteration: it converges linearly anyway, and on the 24 x 48 bias extension it
# took 127 iterations this way instead of 64 but 27% less time (docs/cost.md).
# Such an iteration costs a residual and a back-substitution, so the solve may
# take this many times SNES's iteration limit (40 x 80 cells needed over 25).
PROXIMAL_SECOND_LAG = {"snes_lag_jacobian": -2, "snes_lag_preconditioner": -2}
PROXIMAL_SECOND_ITERATIONS = 4

# MIP's tangent-predictor attempt of a load step gives way to the next predictor
# after this many iterations (LoadStepper._solve_from); a converging MIP step takes
# at most 9 in every measured case (docs/cost.md).
MIP_ATTEMPT_ITERATIONS = 10
# A solve that ran out of iterations with |F| stuck at its round-off floor has
# converged: |F| at least FLOOR_DROP below its start and no lower over the last
# FLOOR_ITERATIONS than before them (a free vibration of amplitude 1e-3 reached
# |F| = 1.7e-11 in two iterations from 6.4e-3 and then wandered there for 23 more
# without meeting the step test; its time step was cut and the trapezoidal rule's
# energy drifted by 2.4e-5 instead of 4e-7, tests/test_dynamics.py).
FLOOR_DROP, FLOOR_ITERATIONS = 1e-6, 5
# The step test (|dx| < stol |x|) ends a solve at the round-off floor of |F|, where |F|
# is at its smallest: it has converged only if its last |F| is within STEP_TEST_NOISE
# of the smallest of the solve.  Measured over the 1172 solves the step test ended in
# ten test files: at most 1.13.  A sheet pulled past its friction limit (no equilibrium)
# flew off to |x| = 3.4e16, where the step test held at |F| = 2.1e7 against 2.0e-3 at
# the start (1e10), and the run had said ok (tests/test_contact.py, 1 run in 53 on 2 ranks).
STEP_TEST_NOISE = 10.0

# Force-driven tools: the relative misfit of their force that ends the secant
# iteration on their positions, and the most secant steps per load step.
TOOL_RTOL, TOOL_ITERATIONS = 1e-9, 30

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
    # MUMPS LU of the whole Jacobian on every rank (PCREDUNDANT: each rank gathers the
    # matrix and factorises it alone), so that a run on 2 ranks repeats to the last digit.
    # "direct" does not: MUMPS's distributed factorisation and solve are asynchronous and
    # add up contributions in the order they arrive, which varies from run to run (the
    # roll-up's Newton iterates differ from the 4th |F| on, by 3e-11; docs/scaling.md,
    # "Determinism on several ranks").  The factorisation does not scale; N times the memory.
    "reproducible": {"ksp_type": "preonly", "pc_type": "redundant", "redundant_pc_type": "lu",
                     "redundant_pc_factor_mat_solver_type": "mumps"},
}


def _set_state(problem, x) -> None:
    """The state to ``x``, and the proximal multipliers' anchor with it while
    ``problem.anchor_follows``: then ``F`` is the saddle-point residual itself and
    ``dF/dx`` its tangent with the multiplier block kept regular
    (:func:`energy.inextensibility_multiplier`)."""
    compat.ghost_update(x)
    compat.assign_vector(problem.state, x)
    if problem.anchor_follows:
        compat.assign_vector(problem.anchor, x)
    problem.refresh_tools()


def assemble_residual(problem, x) -> None:
    """``problem.b = F(x)``; the rows of prescribed dofs hold ``x - g``."""
    start = time.perf_counter()
    _set_state(problem, x)
    compat.assemble_vector_into(problem.b, problem.residual_forms)
    compat.set_bc_residual(problem.b, problem.bcs, x)
    problem.timings.assembly += time.perf_counter() - start


def assemble_jacobian(problem, x=None) -> None:
    """``problem.A = dF/dx`` at ``x`` (default: the current state), prescribed rows
    and columns replaced by identity."""
    start = time.perf_counter()
    if x is not None:
        _set_state(problem, x)
    if problem.strain_points is not None:
        problem.strain_points.follow()
    compat.assemble_matrix_into(problem.A, problem.jacobian_forms, problem.bcs)
    problem.timings.assembly += time.perf_counter() - start


class LinearSolver:
    """A KSP with the options of ``LINEAR_SOLVERS[name]`` (the production
    settings) under a prefix of its own, removed again by :meth:`close`."""

    def __init__(self, comm, name="direct"):
        self.ksp = PETSc.KSP().create(comm)
        self.prefix = f"fibershell_ksp_{id(self)}_"
        self.ksp.setOptionsPrefix(self.prefix)
        self._options = set_options(self.prefix, LINEAR_SOLVERS[name])
        self.ksp.setFromOptions()

    def factor(self, A) -> None:
        """Set up for ``A``: for MUMPS the analysis (first call) and the numeric factorisation."""
        self.ksp.setOperators(A)
        self.ksp.setUp()

    def solve(self, b, x) -> int:
        """``x = A^-1 b`` with the operator of :meth:`factor`; Krylov iterations."""
        self.ksp.solve(b, x)
        if self.ksp.getConvergedReason() <= 0:
            raise RuntimeError(f"linear solve failed (KSP reason {self.ksp.getConvergedReason()})")
        return self.ksp.getIterationNumber()

    def close(self) -> None:
        clear_options(self._options)
        self.ksp.destroy()


def set_options(prefix: str, options: dict) -> list:
    """Put ``options`` into PETSc's (global) options table under ``prefix``; the keys set."""
    table = PETSc.Options()
    for key, value in options.items():
        table[prefix + key] = value
    return [prefix + key for key in options]


def clear_options(keys) -> None:
    """Remove options set by :func:`set_options`.  The table is global and holds
    512 entries: left behind, the options of finished solvers fill it, and a
    later one whose ``id`` Python reuses would inherit them."""
    table = PETSc.Options()
    for key in keys:
        table.delValue(key)


def newton_iteration(problem, x, solver: LinearSolver) -> dict:
    """One Newton iteration at ``x`` as SNES does it: assemble ``F`` and ``J``,
    factorise, solve ``J dx = F``, ``x -= dx``.  Wall seconds of its parts and
    the Krylov iterations (the largest over the ranks)."""
    comm = problem.mesh.comm
    t0 = time.perf_counter()
    assemble_residual(problem, x)
    assemble_jacobian(problem)
    t1 = time.perf_counter()
    solver.factor(problem.A)
    dx = x.duplicate()
    krylov = solver.solve(problem.b, dx)
    t2 = time.perf_counter()
    x.axpy(-1.0, dx)
    dx.destroy()
    return {"assembly_s": comm.allreduce(t1 - t0, op=MPI.MAX), "solve_s": comm.allreduce(t2 - t1, op=MPI.MAX),
            "krylov_iterations": krylov}


class StepFailed(RuntimeError):
    """Newton did not converge and step cutting ran out of tries."""


class Newton:
    """Newton (PETSc SNES) on ``problem``'s equations at one load or time:
    ``residual(x)`` fills ``problem.b`` and ``jacobian(x)`` ``problem.A`` (default:
    :func:`assemble_residual`, :func:`assemble_jacobian`).  ``linear_solver``
    names one of :data:`LINEAR_SOLVERS`; ``options`` are PETSc options over
    :data:`SNES_OPTIONS` and it, passed through under the prefix ``fibershell_<id>_``."""

    def __init__(self, problem, options=None, linear_solver="direct", residual=None, jacobian=None):
        self.problem = problem
        custom = residual or jacobian         # a time stepper's equations: MIP's update does not apply
        residual = residual or (lambda x: assemble_residual(problem, x))
        jacobian = jacobian or (lambda x: assemble_jacobian(problem, x))
        self.snes = PETSc.SNES().create(problem.mesh.comm)
        prefix = f"fibershell_{id(self)}_"
        self.snes.setOptionsPrefix(prefix)
        self.option_values = {**SNES_OPTIONS, **LINEAR_SOLVERS[linear_solver], **(options or {})}
        self._options = set_options(prefix, self.option_values)
        self.snes.setFromOptions()
        self.iterative = self.snes.getKSP().getType() != PETSc.KSP.Type.PREONLY
        def function(snes, x, b):
            residual(x)
            if b.handle != problem.b.handle:    # a line search's work vector (bt, cp, l2)
                problem.b.copy(b)
        self.snes.setFunction(function, problem.b)
        self.snes.setJacobian(lambda snes, x, A, P: jacobian(x), problem.A)
        self.snes.setConvergenceHistory(reset=True)     # each solve's own |F| history
        self.x = compat.petsc_vector(problem.state).copy()
        # MIP (mip.py): the strains before each iteration, from the last iterate or,
        # before the first, from `strain_base` (a load step's converged state), the
        # metric along the load path `strain_path` (c) if set
        self.strain_base, self.strain_path, self._previous = None, None, None
        if problem.strain_points is not None and custom is None:
            self.snes.setUpdate(self._extrapolate_strains)

    def _extrapolate_strains(self, snes, k) -> None:
        """Before Newton iteration ``k``: the strains at the quadrature points by (b)
        of ``mip.py`` from the previous iterate (``k > 0``) or from ``strain_base``,
        the metric then by (c) along ``strain_path`` if set."""
        x = snes.getSolution()
        base = self._previous if k > 0 else self.strain_base
        if base is not None:
            self.problem.strain_points.extrapolate(base, x, self.strain_path if k == 0 else None)
        if self._previous is None:
            self._previous = x.copy()
        else:
            x.copy(self._previous)

    def _set_options(self, options: dict) -> None:
        """Change SNES ``options`` under this solver's prefix (removed by :meth:`close`)."""
        keys = set_options(self.snes.getOptionsPrefix(), options)
        self._options += [key for key in keys if key not in self._options]
        self.snes.setFromOptions()

    def close(self):
        """Remove this solver's PETSc options (:func:`clear_options`) and destroy its SNES."""
        clear_options(self._options)
        self._options = []
        if self._previous is not None:
            self._previous.destroy()
        self.snes.destroy()

    def _solve_at(self, t, guess) -> tuple[bool, int, int]:
        """Newton at load ``t`` from ``guess``: (converged, Newton iterations, Krylov iterations).

        With force-driven tools (:class:`contact.ForceDrive`) Newton is repeated from
        its solution, each time after one secant step on the tools' positions, until
        every tool's force matches its target to :data:`TOOL_RTOL` (at most
        :data:`TOOL_ITERATIONS` times; else the step has not converged)."""
        p = self.problem
        driven = p.driven_tools
        shifts = [float(tool.drive.shift.value) for tool in driven]
        for tool in driven:
            tool.drive.restart()
        ok, its, linear_its = self._drive_tools(t, guess, driven)
        if not ok:                                   # a cut step starts from the converged tools
            for tool, shift in zip(driven, shifts):
                tool.drive.shift.value = shift
        return ok, its, linear_its

    def _drive_tools(self, t, guess, driven) -> tuple[bool, int, int]:
        p = self.problem
        ok, its, linear_its = self._solve_once(t, guess)
        for _ in range(TOOL_ITERATIONS):
            if not ok or not driven:
                return ok, its, linear_its
            forces = [compat.assemble_scalar(tool.drive.force_form) for tool in driven]
            targets = [tool.drive.target(float(p.t.value)) for tool in driven]
            if all(abs(f - g) <= TOOL_RTOL * max(abs(g), 1e-300) for f, g in zip(forces, targets)):
                return ok, its, linear_its
            try:
                for tool, f, g in zip(driven, forces, targets):
                    tool.drive.correct(f, g, compat.assemble_scalar)
            except ValueError:
                return False, its, linear_its
            ok, more, more_linear = self._solve_once(t, compat.petsc_vector(p.state).copy())
            its, linear_its = its + more, linear_its + more_linear
        return False, its, linear_its

    def _solve_once(self, t, guess) -> tuple[bool, int, int]:
        """Newton at load ``t`` from ``guess``, the tools where they are.

        Proximal multipliers (``problem.anchor``) take two Newton solves.  The first
        keeps the anchor at the last converged multipliers: where ``q`` is not
        determined (fibres held at both ends) the anchor fixes it, while the
        iterates stretch such fibres.  The second starts from that solution and
        moves the anchor to every iterate, so it converges to the saddle point
        itself, with the larger proximal step of :data:`PROXIMAL_FACTORS`
        (:meth:`_proximal_newton`)."""
        p = self.problem
        p.t.value = t
        p.update_boundary_values()
        guess.copy(self.x)
        compat.set_bc_values(self.x, p.bcs)
        anchor = compat.petsc_vector(p.anchor).copy() if p.anchor is not None else None
        ok, its, linear_its = self._newton() if anchor is None else self._proximal_newton()
        if ok:
            compat.assign_vector(p.state, self.x)
        elif anchor is not None:
            compat.assign_vector(p.anchor, anchor)
        if anchor is not None:
            anchor.destroy()
        return ok, its, linear_its

    def _proximal_newton(self) -> tuple[bool, int, int]:
        """The two Newton solves of :meth:`_solve_once`.  The second, anchor
        following and its tangent that of its first iteration
        (:data:`PROXIMAL_SECOND_LAG`, up to :data:`PROXIMAL_SECOND_ITERATIONS`
        times SNES's iteration limit), stops at the first's target
        ``|F| <= rtol |F(guess)|``: its own start is already close to it."""
        p = self.problem
        ok, its, linear_its = self._newton()
        if not ok:
            return ok, its, linear_its
        start = self.snes.getConvergenceHistory()[0][0]
        rtol, atol, stol, max_it = self.snes.getTolerances()
        self._set_options({**PROXIMAL_SECOND_LAG, "snes_max_it": PROXIMAL_SECOND_ITERATIONS * max_it})
        self.snes.setTolerances(atol=max(atol, rtol * start))
        p.anchor_follows, p.proximal_factor.value = True, PROXIMAL_FACTORS[1]
        try:
            ok, more, more_linear = self._newton()
        finally:
            p.anchor_follows, p.proximal_factor.value = False, PROXIMAL_FACTORS[0]
            self._set_options({**{key: self.option_values.get(key, 1) for key in PROXIMAL_SECOND_LAG},
                               "snes_max_it": max_it})
        return ok, its + more, linear_its + more_linear

    def _newton(self) -> tuple[bool, int, int]:
        p = self.problem
        start, assembly_before = time.perf_counter(), p.timings.assembly
        try:
            self.snes.solve(None, self.x)
        finally:
            self.strain_base = self.strain_path = None
            if p.strain_points is not None:
                p.strain_points.release()
        # the linear solves: SNES time less the assembly done in its callbacks
        p.timings.solve += time.perf_counter() - start - (p.timings.assembly - assembly_before)
        reason, its = self.snes.getConvergedReason(), self.snes.getIterationNumber()
        Reason = PETSc.SNES.ConvergedReason
        if reason == Reason.DIVERGED_LINEAR_SOLVE:
            # MUMPS keeps a failed factorisation's error (INFOG(1) < 0) and PETSc then skips
            # every later numeric factorisation: without the reset every retry failed too.
            # PCREDUNDANT ("reproducible") keeps its failure through a reset: a new PC
            ksp = self.snes.getKSP()
            ksp.reset()
            pc = PETSc.PC().create(ksp.getComm())
            pc.setOptionsPrefix(ksp.getOptionsPrefix())
            ksp.setPC(pc)
            ksp.setFromOptions()
        ok = (reason > 0 and (reason != Reason.CONVERGED_SNORM_RELATIVE or self._at_smallest())
              or reason == Reason.DIVERGED_MAX_IT and self._at_floor()) and np.isfinite(self.snes.getFunctionNorm())
        return ok, its, self.snes.getLinearSolveIterations()

    def _at_smallest(self) -> bool:
        """Whether this solve's last |F| is within :data:`STEP_TEST_NOISE` of its smallest."""
        history = self.snes.getConvergenceHistory()[0]
        return bool(history[-1] <= STEP_TEST_NOISE * min(history))

    def _at_floor(self) -> bool:
        """Whether this solve's |F| stopped at its round-off floor (:data:`FLOOR_DROP`)."""
        history = list(self.snes.getConvergenceHistory()[0])
        before, tail = history[:-FLOOR_ITERATIONS], history[-FLOOR_ITERATIONS:]
        return bool(before and max(tail) <= FLOOR_DROP * history[0] and min(tail) >= min(before))


class LoadStepper(Newton):
    """Newton (PETSc SNES) along the load path ``t: 0 -> 1``.

    ``steps`` equal steps are tried; a diverged step is retried with half the
    increment, at most ``max_cuts`` times in a row and never below
    ``1/steps / 2^max_cuts``, and the increment doubles
    again (up to ``1/steps``) after a step that took at most ``easy_iterations``.
    Each step starts from the tangent predictor (the linearised response to
    the load and boundary-value increment, solved at the last converged state),
    the last state or the secant extrapolation of the last two states, whichever
    has the smaller residual; with MIP from the tangent first
    (:meth:`_order_predictors`).  Setting only the new boundary values and
    starting from the last state would strain the first cell layer by the whole
    increment; on fine meshes that start can fold the sheet over (a spurious but
    stable equilibrium, since ``J`` is orientation-blind).  ``linear=True`` solves the
    geometrically linear problem: the tangent predictor from the reference
    state to ``t = 1`` is the answer (one linear solve, no Newton).
    ``options`` and ``linear_solver`` as for :class:`Newton`.
    """

    def __init__(self, problem, steps=1, max_cuts=6, options=None, log=print,
                 easy_iterations=5, linear_solver="direct", linear=False):
        super().__init__(problem, options, linear_solver)
        self.steps, self.max_cuts, self.log = steps, max_cuts, log
        self.linear = linear
        self.easy_iterations = easy_iterations
        self.min_step = 1.0 / steps / 2 ** max_cuts
        self.history = []   # one dict per converged step

    def _residual_norm(self, t, state) -> float:
        """|F| at load ``t`` and ``state`` (boundary values imposed)."""
        p = self.problem
        p.t.value = t
        p.update_boundary_values()
        trial = state.copy()
        compat.set_bc_values(trial, p.bcs)
        assemble_residual(p, trial)
        norm = p.b.norm()
        trial.destroy()
        return norm

    def _tangent_guess(self, t_saved, t, saved, guess):
        """``guess = saved + dx`` with ``K dx = -F(saved; t) - K (g(t) - saved)`` and the
        tangent ``K`` at the converged state ``saved`` and its load ``t_saved``."""
        p = self.problem
        p.t.value = t_saved
        assemble_jacobian(p, saved)     # also refreshes the ghosts of `saved`, which the lifting reads
        p.t.value = t
        p.update_boundary_values()
        start = time.perf_counter()
        compat.assemble_predictor_rhs(p.b, p.residual_forms, p.jacobian_forms, p.bcs, saved)
        p.timings.assembly += time.perf_counter() - start
        start = time.perf_counter()
        ksp = self.snes.getKSP()
        ksp.setOperators(p.A)
        ksp.solve(p.b, guess)
        p.timings.solve += time.perf_counter() - start
        guess.axpy(1.0, saved)
        compat.ghost_update(guess)

    def _order_predictors(self, target, candidates: dict) -> list:
        """The predictors of a step to ``target``, ``[(name, start vector)]`` in the
        order they are tried.

        ``candidates`` are the tangent, the last state and the secant, by name.
        Standard Newton tries the one with the smallest residual.  MIP
        (``solver.newton = "mip"``) tries the tangent first, since its strains
        linearised along the tangent are those of a consistent linear step (on the
        roll-up 4-6 iterations per step against 7-9 from the best-residual start,
        docs/cost.md), and the better of the other two should the tangent's attempt
        give up (:meth:`_give_up_early`).  Not with proximal multipliers: the second
        of their two solves raises ``|F|`` in its first iteration by design (the
        anchor moves), which the give-up test would take for divergence (the bias
        extension, 8 x 16: 176 iterations instead of 101), and there MIP keeps the
        standard choice.  Candidates not returned are destroyed."""
        rest = dict(candidates)
        p = self.problem
        tangent_first = p.strain_points is not None and p.anchor is None
        first = [("tangent", rest.pop("tangent"))] if tangent_first else []
        best = min(rest, key=lambda name: self._residual_norm(target, rest[name]))
        for name, c in rest.items():
            if name != best:
                c.destroy()
        return first + [(best, rest[best])]

    def _give_up_early(self, on: bool) -> None:
        """Make SNES stop after :data:`MIP_ATTEMPT_ITERATIONS` or as soon as ``|F|``
        exceeds its start (``on``), or restore this solver's options.  A MIP step from
        the tangent predictor that converges cuts ``|F|`` tenfold in its first
        iteration; the one that diverged on the roll-up rose above its start in the
        third (docs/cost.md)."""
        limits = ({"snes_max_it": min(MIP_ATTEMPT_ITERATIONS, self.snes.getTolerances()[3]),
                   "snes_divergence_tolerance": 1.0} if on else
                  {key: self.option_values[key] for key in ("snes_max_it", "snes_divergence_tolerance")})
        self._set_options(limits)

    def _solve_from(self, t, target, saved, predictors, path=None) -> tuple[bool, int, int, str]:
        """Newton to ``target`` from each of ``predictors`` (:meth:`_order_predictors`)
        in turn until one converges: (converged, Newton iterations of all attempts,
        Krylov iterations, the predictor that converged).  Every attempt but the last
        may give up early (:meth:`_give_up_early`).  With MIP the first iteration's
        strains are linearised along the predictor, (b) of ``mip.py``, and the metric
        is extrapolated along ``path`` (the last two converged states and the ratio of
        the steps, (c)) unless the attempt starts from the last state."""
        p = self.problem
        its = linear_its = 0
        for n, (name, start) in enumerate(predictors):
            if n:
                compat.assign_vector(p.state, saved)   # the failed attempt's iterates are in it
                p.t.value = t
            last = n == len(predictors) - 1
            if not last:
                self._give_up_early(True)
            self.strain_base = saved          # MIP: the first iteration's strains, (b) or (c)
            self.strain_path = path if name != "last state" else None
            try:
                ok, more, more_linear = self._solve_at(target, start)
            finally:
                if not last:
                    self._give_up_early(False)
            its, linear_its = its + more, linear_its + more_linear
            if ok:
                return ok, its, linear_its, name
            if not last:
                self.log(f"  step to t = {target:.6g}: no convergence in {more} iterations from the "
                         f"{name} predictor; trying the {predictors[n + 1][0]} one")
        return False, its, linear_its, name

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
            predictors = [("tangent", guess)]
            if previous is not None:
                secant = saved.copy()
                secant.axpy((target - t) / (t - t_previous), saved - previous)
                predictors = self._order_predictors(
                    target, {"tangent": guess.copy(), "last state": saved.copy(), "secant": secant})
            path = None if previous is None else ((previous, saved), (target - t) / (t - t_previous))
            ok, its, linear_its, predictor = self._solve_from(t, target, saved, predictors, path)
            if previous is not None:
                for _, start in predictors:
                    start.destroy()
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
            t_previous, t, step_cuts, cuts = t, target, cuts, 0
            # A cut step doubles back towards 1/steps after an easy one only: growing after
            # harder ones too (by sqrt(4 easy / its), as the time stepper does) cost more
            # failed attempts here (the roll-up in 1 step with MIP: 208 iterations, not 106)
            if its <= self.easy_iterations:
                dt = min(2 * dt, 1.0 / self.steps)
            compat.petsc_vector(p.state).copy(saved)
            self.history.append({"t": t, "newton_iterations": its, "linear_iterations": linear_its,
                                 "cuts": step_cuts, "predictor": predictor})
            krylov = f"{linear_its} Krylov iterations, " if self.iterative else ""
            self.log(f"  t = {t:.6g}: converged in {its} Newton iterations "
                     f"({krylov}|F| = {self.snes.getFunctionNorm():.2e})")
            if on_step is not None:
                on_step(t)
        p.t.value = 1.0
        return self.history
