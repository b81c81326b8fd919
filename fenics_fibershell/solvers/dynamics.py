"""Implicit dynamics: the theory's inertia term, integrated in time by generalized-alpha.

With the inertial virtual work ``G_in = int rho0 a . v dA`` (director inertia
neglected, :mod:`modes`) the semi-discrete momentum balance is

    M a + C v + R(x, t) = 0,

``R`` the static residual (internal minus external forces, at physical time
``t``), ``M`` the consistent mass matrix and ``C = c_M M + c_K K0`` optional
Rayleigh damping (``K0`` the tangent at the initial state).  Generalized-alpha
(Chung & Hulbert, J. Appl. Mech. 60 (1993) 371) weights the balance between the
step's ends,

    M a_(n+1-am) + C v_(n+1-af) + (1 - af) R(x_(n+1), t_(n+1)) + af R(x_n, t_n) = 0,

with Newmark's updates ``x_(n+1) = x_n + dt v_n + dt^2 ((1/2 - beta) a_n + beta a_(n+1))``,
``v_(n+1) = v_n + dt ((1 - gamma) a_n + gamma a_(n+1))`` and, from the spectral
radius ``rho_inf`` at infinite frequency, ``am = (2 rho_inf - 1)/(rho_inf + 1)``,
``af = rho_inf/(rho_inf + 1)``, ``gamma = 1/2 - am + af``, ``beta = (1 - am + af)^2/4``:
second order, unconditionally stable, and dissipating the highest modes by
``rho_inf`` per step (``rho_inf = 1`` is the trapezoidal rule, Newmark's average
acceleration, which dissipates nothing).  The residual is weighted at the ends
rather than evaluated at an intermediate state, so ``R`` is exactly the static
solver's and a constraint ``g = 0`` that holds at ``t_n`` holds at ``t_(n+1)``.

Energies (``result.json``'s time series): the kinetic ``T = v.M v/2``; the
strain energy ``U``, the work of the internal forces, by Simpson's rule over
each step (one residual at the step's midpoint; from the reference state to the
initial state by Gauss-Legendre), and in the same way the external work of
the loads; the work of the supports on prescribed motions; the damping
dissipation, the work of the damping force ``C v_(n+1-af)`` over each step.  Their balance
``T + U - W_ext - W_supports + D`` stays at its initial value up to the
integrator's own dissipation (none for ``rho_inf = 1`` but an ``O(dt^2)``
drift on nonlinear problems).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from fenics_fibershell import compat
from fenics_fibershell.solvers.modes import vibration_modes
from fenics_fibershell.solvers.solver import LinearSolver, Newton, StepFailed, assemble_jacobian, assemble_residual

SAME = PETSc.Mat.Structure.SAME_NONZERO_PATTERN


@dataclass(frozen=True)
class GeneralizedAlpha:
    """Chung & Hulbert's parameters for the spectral radius ``rho_inf`` in [0, 1]."""
    rho_inf: float

    @property
    def alpha_m(self) -> float:
        return (2 * self.rho_inf - 1) / (self.rho_inf + 1)

    @property
    def alpha_f(self) -> float:
        return self.rho_inf / (self.rho_inf + 1)

    @property
    def gamma(self) -> float:
        return 0.5 - self.alpha_m + self.alpha_f

    @property
    def beta(self) -> float:
        return 0.25 * (1 - self.alpha_m + self.alpha_f) ** 2

    def amplification(self, omega_dt: float) -> np.ndarray:
        """The one-step map of ``(x, dt v, dt^2 a)`` for the undamped oscillator
        ``a + omega^2 x = 0`` with ``omega dt = omega_dt``."""
        am, af, g, b, w2 = self.alpha_m, self.alpha_f, self.gamma, self.beta, omega_dt ** 2
        # unknowns (x1, v1, a1) in units of (1, dt, dt^2); rows: Newmark x, Newmark v, balance
        lhs = np.array([[1.0, 0.0, -b], [0.0, 1.0, -g], [(1 - af) * w2, 0.0, 1 - am]])
        rhs = np.array([[1.0, 1.0, 0.5 - b], [0.0, 1.0, 1 - g], [-af * w2, 0.0, -am]])
        return np.linalg.solve(lhs, rhs)

    def spectral_radius(self, omega_dt: float) -> float:
        """Largest modulus of :meth:`amplification`'s eigenvalues: the amplitude
        ratio per step of a free vibration at ``omega dt``."""
        return float(np.max(np.abs(np.linalg.eigvals(self.amplification(omega_dt)))))


class TimeStepper(Newton):
    """Generalized-alpha from ``t = 0`` to ``t_end`` in steps ``dt`` (physical time).

    ``mass`` is the :class:`modes.MassMatrix`; ``damping = (c_M, c_K)`` the Rayleigh coefficients (1/time, time).  The initial
    state is ``problem.state``, the initial velocity ``velocity`` (a PETSc vector
    of the state's layout, or None for rest); the initial acceleration solves the
    balance at ``t = 0``.  A step whose Newton diverges is retried with half the
    step, at most ``max_cuts`` times in a row, and the step grows back to ``dt``
    by the Newton iterations of each converged step (:meth:`_grown_step`).  ``options`` and
    ``linear_solver`` as for :class:`solver.Newton`."""

    def __init__(self, problem, mass, dt, t_end, rho_inf=1.0, damping=(0.0, 0.0), max_cuts=6,
                 options=None, log=print, linear_solver="direct", velocity=None, easy_iterations=4):
        super().__init__(problem, options, linear_solver, residual=self._residual, jacobian=self._jacobian)
        self.scheme = GeneralizedAlpha(rho_inf)
        self.dt, self.t_end, self.max_cuts, self.log = float(dt), float(t_end), max_cuts, log
        self.min_step, self.easy_iterations = dt / 2 ** max_cuts, easy_iterations
        self.mass = mass
        self.M_full = mass.assemble()                  # every dof's mass: kinetic energy
        self.M = self.M_full.copy()                         # the balance's rows: none at prescribed dofs
        self._prescribed = compat.bc_dofs(problem.W, problem.bcs)
        self._multipliers = np.concatenate([np.empty(0, np.int64)] + [compat.owned_global_dofs(problem.W, k + 1)
                                                                     for k in range(len(problem.q))])
        compat.zero_rows(self.M, self._prescribed)
        self.C = self._damping(*damping)
        x = compat.petsc_vector(problem.state)
        self.x_n = x.copy()
        self.v_n = velocity.copy() if velocity is not None else x.duplicate()
        if velocity is None:
            self.v_n.zeroEntries()
        self.a_n, self.R_n = x.duplicate(), x.duplicate()
        self._work = [x.duplicate() for _ in range(2)]   # the step's end acceleration, velocity
        self.h = self.dt                                   # the current step
        self.t = 0.0
        self.history = []

    # -- matrices ----------------------------------------------------------------
    def _damping(self, c_M, c_K):
        if c_M == 0.0 and c_K == 0.0:
            return None
        C = self.M.copy()
        C.scale(c_M)
        if c_K:
            p = self.problem
            assemble_jacobian(p, compat.petsc_vector(p.state))
            K0 = p.A.copy()
            # neither prescribed dofs nor multipliers damp
            compat.zero_rows(K0, np.concatenate([self._prescribed, self._multipliers]).astype(np.int32), columns=True)
            C.axpy(c_K, K0, structure=SAME)
            K0.destroy()
        return C

    # -- the step's equations ------------------------------------------------------
    def _end_rates(self, x, a, v):
        """Newmark's acceleration ``a`` and velocity ``v`` at the step's end for state ``x``."""
        s, h = self.scheme, self.h
        x.copy(a)
        a.axpy(-1.0, self.x_n)
        a.axpy(-h, self.v_n)
        a.scale(1.0 / (s.beta * h * h))
        a.axpy(-(0.5 / s.beta - 1.0), self.a_n)
        self.v_n.copy(v)
        v.axpy(h * (1 - s.gamma), self.a_n)
        v.axpy(h * s.gamma, a)

    def _residual(self, x):
        s, p = self.scheme, self.problem
        assemble_residual(p, x)
        b = p.b
        b.scale(1 - s.alpha_f)
        b.axpy(s.alpha_f, self.R_n)
        a, v = self._work
        self._end_rates(x, a, v)
        a.scale(1 - s.alpha_m)
        a.axpy(s.alpha_m, self.a_n)
        self.M.multAdd(a, b, b)
        if self.C is not None:
            v.scale(1 - s.alpha_f)
            v.axpy(s.alpha_f, self.v_n)
            self.C.multAdd(v, b, b)

    def _jacobian(self, x):
        s, p, h = self.scheme, self.problem, self.h
        assemble_jacobian(p, x)
        p.A.scale(1 - s.alpha_f)
        p.A.axpy((1 - s.alpha_m) / (s.beta * h * h), self.M, structure=SAME)
        if self.C is not None:
            p.A.axpy((1 - s.alpha_f) * s.gamma / (s.beta * h), self.C, structure=SAME)

    # -- running --------------------------------------------------------------------
    def _forces(self, x, t):
        """``(f_int, r_loads)`` at state ``x`` and time ``t``: the internal forces and
        the loads' residual ``-f_ext``, every dof (no boundary rows).  Leaves the
        problem's state at ``x``."""
        p = self.problem
        p.t.value = self.load_parameter(t)
        compat.ghost_update(x)
        compat.assign_vector(p.state, x)
        f_int, r_loads = x.duplicate(), x.duplicate()
        compat.assemble_vector_into(f_int, p.internal_forms)
        compat.assemble_vector_into(r_loads, p.load_forms)
        return f_int, r_loads

    def _initial_strain_energy(self, points=8) -> float:
        """``U(x0) = int_0^1 f_int(s x0) . x0 ds`` by Gauss-Legendre (the internal forces
        are conservative: the straight path in state space is as good as any)."""
        s, w = np.polynomial.legendre.leggauss(points)
        energy, trial = 0.0, self.x_n.duplicate()
        for node, weight in zip(0.5 * (s + 1), 0.5 * w):
            self.x_n.copy(trial)
            trial.scale(node)
            f_int, r_loads = self._forces(trial, 0.0)
            energy += weight * f_int.dot(self.x_n)
            f_int.destroy(), r_loads.destroy()
        trial.destroy()
        compat.assign_vector(self.problem.state, self.x_n)
        return energy

    def _prescribed_rates(self):
        """Velocity and acceleration of the prescribed dofs at ``t = 0`` from the
        prescribed motion (one-sided second-order differences over ``dt/1000``):
        a support that starts moving starts with its own speed, and the
        trapezoidal recursion of its rates stays consistent with it."""
        p, d = self.problem, 1e-3 * self.dt
        values = []
        for k in range(3):
            p.t.value = self.load_parameter(k * d)
            p.update_boundary_values()
            g = self.x_n.copy()
            compat.set_bc_values(g, p.bcs)
            values.append(g.getValues(self._prescribed))
            g.destroy()
        g0, g1, g2 = values
        self.v_n.setValues(self._prescribed, (-3 * g0 + 4 * g1 - g2) / (2 * d))
        self.a_n.setValues(self._prescribed, (g0 - 2 * g1 + g2) / d ** 2)
        for vec in (self.v_n, self.a_n):
            vec.assemble()
            compat.ghost_update(vec)

    def _initial_acceleration(self):
        """``M a0 = -R(x0, 0) - C v0`` on the free displacement dofs, with the
        prescribed dofs' acceleration from :meth:`_prescribed_rates`; zero at the
        multipliers (massless)."""
        p = self.problem
        self._prescribed_rates()
        p.t.value = self.load_parameter(0.0)
        p.update_boundary_values()
        assemble_residual(p, self.x_n)
        p.b.copy(self.R_n)
        rhs = p.b.copy()
        rhs.scale(-1.0)
        rhs.axpy(-1.0, self.M * self.a_n)          # the supports' acceleration drives the free dofs
        if self.C is not None:
            rhs.axpy(-1.0, self.C * self.v_n)
        massless = np.concatenate([self._prescribed, self._multipliers]).astype(np.int32)
        M = self.M.copy()
        compat.zero_rows(M, massless, diagonal=1.0, columns=True)
        rhs.setValues(self._multipliers.astype(np.int32), np.zeros(len(self._multipliers)))
        rhs.setValues(self._prescribed, self.a_n.getValues(self._prescribed))
        rhs.assemble()
        solver = LinearSolver(p.mesh.comm)
        solver.factor(M)
        solver.solve(rhs, self.a_n)
        solver.close()
        M.destroy(), rhs.destroy()
        compat.ghost_update(self.a_n)

    def _energy_terms(self, v, a, f_int, r_loads):
        """Kinetic energy and the support forces ``(M a + C v + f_int + r_loads)`` at the
        prescribed dofs (the force the supports exert on the sheet)."""
        kinetic = 0.5 * v.dot(self.M_full * v)
        support = self.M_full * a
        if self.C is not None:
            support.axpy(1.0, self.C * v)
        support.axpy(1.0, f_int)
        support.axpy(1.0, r_loads)
        self._keep_prescribed(support)
        return kinetic, support

    def _keep_prescribed(self, vec):
        """Zero ``vec`` but at the prescribed dofs."""
        mask = vec.duplicate()
        mask.setValues(self._prescribed, np.ones(len(self._prescribed)))
        mask.assemble()
        vec.pointwiseMult(vec, mask)
        mask.destroy()

    def run(self, on_step=None):
        """Integrate to ``t_end``; ``on_step(t)`` after every converged step.  Returns
        the energies' time series (dict of lists, key ``t`` the times).

        Raises :class:`solver.StepFailed` (the last converged state stays in ``u``)."""
        p = self.problem
        start = time.perf_counter()
        self._initial_acceleration()
        f_int, r_loads = self._forces(self.x_n, 0.0)
        kinetic, support = self._energy_terms(self.v_n, self.a_n, f_int, r_loads)
        strain = self._initial_strain_energy()
        e = {"t": [0.0], "kinetic": [kinetic], "strain": [strain], "external_work": [0.0],
             "support_work": [0.0], "damping_dissipation": [0.0], "total": [kinetic + strain]}
        self.energies = e                  # complete up to the last converged step, also if a step fails
        self.log(f"  initial state: kinetic {kinetic:.6g}, strain {strain:.6g} "
                 f"({time.perf_counter() - start:.1f} s)")
        t, cuts = 0.0, 0
        x_new, a_new, v_new, guess = (self.x_n.duplicate() for _ in range(4))
        while not self._finished(t, e):
            self.h = min(self.h, self.t_end - t)
            self.t, h = t, self.h
            self._predict(guess)
            ok, its, linear_its = self._solve_at(self.load_parameter(t + h), guess)
            if not ok:
                compat.assign_vector(p.state, self.x_n)
                cuts += 1
                if cuts > self.max_cuts or 0.5 * h < self.min_step:
                    raise StepFailed(f"Newton diverged at time {t + h:.6g} after {cuts - 1} step cuts "
                                     f"(step {h:.3g}, smallest allowed {self.min_step:.3g}; last converged "
                                     f"t = {t:.6g}, SNES reason {self.snes.getConvergedReason()})")
                self.h = 0.5 * h
                self.log(f"  step to t = {t + h:.6g} diverged ({its} its): cutting to dt = {self.h:.4g}")
                continue
            self.x.copy(x_new)
            self._end_rates(x_new, a_new, v_new)
            # energies over the step: Simpson for the forces' work, trapezoidal for damping
            dx = x_new - self.x_n
            mid = self.x_n + 0.5 * dx
            f_mid, r_mid = self._forces(mid, t + 0.5 * h)
            f_new, r_new = self._forces(x_new, t + h)
            kinetic, support_new = self._energy_terms(v_new, a_new, f_new, r_new)
            e["t"].append(t + h)
            e["kinetic"].append(kinetic)
            e["strain"].append(e["strain"][-1] + dx.dot(f_int + 4 * f_mid + f_new) / 6)
            e["external_work"].append(e["external_work"][-1] - dx.dot(r_loads + 4 * r_mid + r_new) / 6)
            e["support_work"].append(e["support_work"][-1] + self._support_work(dx, v_new, support, support_new))
            e["damping_dissipation"].append(e["damping_dissipation"][-1] + self._damping_work(dx, v_new))
            e["total"].append(self.balance(e))
            for vec in (dx, mid, f_mid, r_mid, f_int, r_loads, support):
                vec.destroy()
            f_int, r_loads, support = f_new, r_new, support_new
            # the new state becomes the step's start
            x_new.copy(self.x_n), v_new.copy(self.v_n), a_new.copy(self.a_n)
            p.t.value = self.load_parameter(t + h)
            assemble_residual(p, self.x_n)
            p.b.copy(self.R_n)
            t, step_cuts, cuts = t + h, cuts, 0
            self.h = self._grown_step(its)
            self.history.append({"t": t, "newton_iterations": its, "linear_iterations": linear_its,
                                 "cuts": step_cuts})
            self.log(f"  t = {t:.6g}: {its} Newton iterations, kinetic {kinetic:.4g}, "
                     f"total {e['total'][-1]:.6g}")
            if on_step is not None:
                on_step(t)
        self.t = t
        return e

    def _grown_step(self, iterations) -> float:
        """The step after a converged one that took ``iterations`` Newton iterations:
        ``h min(2, sqrt(4 easy_iterations / iterations))``, at least ``h``, at most ``dt``.
        An easy step doubles; a harder one grows by less, down to none at 4 times
        ``easy_iterations`` (the square root: the rule of arc-length codes, Ramm 1981).
        Contact keeps a drape's steps at 9-22 iterations whatever their size, so a step
        cut once never came back by doubling alone (docs/draping.md)."""
        factor = np.sqrt(4 * self.easy_iterations / max(iterations, 1))
        return min(self.h * float(np.clip(factor, 1.0, 2.0)), self.dt)

    def load_parameter(self, t: float) -> float:
        """The value of the scene's ``t`` at physical time ``t`` (here the same)."""
        return t

    def _finished(self, t, energies) -> bool:
        return t >= self.t_end * (1 - 1e-12)

    def _predict(self, guess):
        """The start of Newton: the state moved on at constant velocity, or also at
        constant acceleration, whichever leaves the smaller residual.  A started
        sheet that is not in equilibrium has an initial acceleration in its stiff
        (membrane) directions too, and moving on with it can leave Newton far
        outside its basin; the constant-velocity start leaves residual ``R_n``."""
        p, h = self.problem, self.h
        p.t.value = self.load_parameter(self.t + h)
        p.update_boundary_values()
        best = None
        for acceleration in (0.0, 0.5 * h * h):
            trial = self.x_n.copy()
            trial.axpy(h, self.v_n)
            trial.axpy(acceleration, self.a_n)
            compat.set_bc_values(trial, p.bcs)
            self._residual(trial)
            norm = p.b.norm()
            if best is None or norm < best:
                best = norm
                trial.copy(guess)
            trial.destroy()

    def _support_work(self, dx, v_new, support, support_new) -> float:
        """The work of the support forces over a step: the trapezoid of their values
        at the step's ends (``support``, ``support_new``)."""
        return 0.5 * dx.dot(support + support_new)

    def _damping_work(self, dx, v_new) -> float:
        """The work ``dx . C v_(n+1-af)`` of the damping force over a step, as the
        balance applies it (a trapezoid of ``v.C v`` would also count the
        undamped step-to-step oscillation the trapezoidal rule can carry in its
        stiff modes)."""
        if self.C is None:
            return 0.0
        s = self.scheme
        v = v_new.copy()
        v.scale(1 - s.alpha_f)
        v.axpy(s.alpha_f, self.v_n)
        work = dx.dot(self.C * v)
        v.destroy()
        return work

    @staticmethod
    def balance(e) -> float:
        """``T + U - W_ext - W_supports + D`` at the last recorded time."""
        return (e["kinetic"][-1] + e["strain"][-1] - e["external_work"][-1] - e["support_work"][-1]
                + e["damping_dissipation"][-1])

    def close(self):
        super().close()
        for m in (self.M_full, self.M, self.C):
            if m is not None:
                m.destroy()


class EnergyConserving(TimeStepper):
    """The midpoint rule with the averaged force (a discrete gradient: the
    "average vector field" scheme), which keeps the energy of a conservative
    nonlinear problem where the trapezoidal rule, for all its linear energy
    conservation, can gain energy without bound (Simo & Tarnow, ZAMP 43 (1992)
    757; measured on the large-amplitude cantilever, docs/dynamics.md):

        x_(n+1) - x_n = dt (v_n + v_(n+1)) / 2,
        M (v_(n+1) - v_n) / dt + C (v_n + v_(n+1)) / 2 + int_0^1 R(x_n + s (x_(n+1) - x_n), t_(n+1/2)) ds = 0.

    If ``R = dU/dx - f`` the force term is exactly ``(U(x_(n+1)) - U(x_n)) / |dx|``
    along the step, so ``T + U`` changes by the loads' work and the damping's
    dissipation only.  The ``s``-integral takes ``points`` Gauss-Legendre points
    (exact for a strain energy of degree ``2 points`` along the step: the
    membrane energy is quartic), each Newton iteration one residual and one
    tangent per point.  Second order, no numerical dissipation; without
    Lagrange multipliers (a constraint averaged over the step would not hold at
    its end).  Arguments as for :class:`TimeStepper` (no ``rho_inf``)."""

    def __init__(self, problem, mass, dt, t_end, damping=(0.0, 0.0), points=3, **kwargs):
        if problem.q:
            raise ValueError("the energy-conserving scheme has no Lagrange multipliers: use generalized_alpha")
        super().__init__(problem, mass, dt, t_end, rho_inf=1.0, damping=damping, **kwargs)
        nodes, weights = np.polynomial.legendre.leggauss(points)
        self._nodes, self._weights = 0.5 * (nodes + 1), 0.5 * weights
        self._tangent = None                 # the averaged tangent, in the pattern of problem.A
        self._trial = self.x_n.duplicate()

    def _along(self, x, node):
        """The state ``x_n + node (x - x_n)`` in ``self._trial``."""
        x.copy(self._trial)
        self._trial.scale(node)
        self._trial.axpy(1.0 - node, self.x_n)
        return self._trial

    def _averaged_force(self, x):
        """``int_0^1 R(x_n + s (x - x_n), t_(n+1/2)) ds`` by Gauss-Legendre (a new vector;
        the prescribed rows hold the forces there, not ``x - g``)."""
        p = self.problem
        p.t.value = self.load_parameter(self.t + 0.5 * self.h)
        start = time.perf_counter()
        force = x.duplicate()
        force.zeroEntries()
        for node, weight in zip(self._nodes, self._weights):
            compat.ghost_update(self._along(x, node))
            compat.assign_vector(p.state, self._trial)
            compat.assemble_vector_into(p.b, p.residual_forms)
            force.axpy(weight, p.b)
        p.timings.assembly += time.perf_counter() - start
        return force

    def _residual(self, x):
        p, h = self.problem, self.h
        force = self._averaged_force(x)
        # M (v_(n+1) - v_n) / dt = 2 M (x - x_n - dt v_n) / dt^2, and v_mid = (x - x_n) / dt
        dx, work = x.copy(), x.duplicate()
        dx.axpy(-1.0, self.x_n)
        if self.C is not None:
            self.C.mult(dx, work)
            force.axpy(1.0 / h, work)
        dx.axpy(-h, self.v_n)
        self.M.mult(dx, work)
        force.axpy(2.0 / h ** 2, work)
        force.copy(p.b)
        p.t.value = self.load_parameter(self.t + h)
        p.update_boundary_values()
        compat.set_bc_residual(p.b, p.bcs, x)          # the prescribed rows: x - g at the step's end
        for vec in (force, dx, work):
            vec.destroy()

    def _jacobian(self, x):
        p, h = self.problem, self.h
        p.t.value = self.load_parameter(self.t + 0.5 * h)
        for k, (node, weight) in enumerate(zip(self._nodes, self._weights)):
            assemble_jacobian(p, self._along(x, node))
            if self._tangent is None:
                self._tangent = p.A.copy()
            if k == 0:
                self._tangent.zeroEntries()
            self._tangent.axpy(weight * node, p.A, structure=SAME)
        self._tangent.copy(p.A, structure=SAME)
        compat.zero_rows(p.A, self._prescribed, diagonal=1.0)
        p.A.axpy(2.0 / h ** 2, self.M, structure=SAME)
        if self.C is not None:
            p.A.axpy(1.0 / h, self.C, structure=SAME)
        p.t.value = self.load_parameter(self.t + h)
        compat.assign_vector(p.state, x)

    def _support_work(self, dx, v_new, support, support_new) -> float:
        """The work ``dx . f_s`` of the force the step's balance applies at the
        prescribed dofs, ``f_s = M (v_(n+1) - v_n)/dt + C v_mid + int R ds`` there:
        with it the discrete energy balance closes as the scheme's does."""
        force = self._averaged_force(self.x)
        rate = v_new - self.v_n
        force.axpy(1.0 / self.h, self.M_full * rate)
        if self.C is not None:
            force.axpy(1.0 / self.h, self.C * dx)
        self._keep_prescribed(force)
        work = dx.dot(force)
        for vec in (force, rate):
            vec.destroy()
        return work

    def _end_rates(self, x, a, v):
        """``v_(n+1) = 2 (x - x_n)/dt - v_n`` and the step's mean acceleration
        ``(v_(n+1) - v_n)/dt`` (the scheme has no acceleration of its own; the
        predictor and the support forces use it)."""
        h = self.h
        x.copy(v)
        v.axpy(-1.0, self.x_n)
        v.scale(2.0 / h)
        v.axpy(-1.0, self.v_n)
        v.copy(a)
        a.axpy(-1.0, self.v_n)
        a.scale(1.0 / h)

    def close(self):
        super().close()
        self._trial.destroy()
        if self._tangent is not None:
            self._tangent.destroy()


class Relaxation(TimeStepper):
    """Damped dynamics as a static solver: the static scene's load path ``t: 0 -> 1``
    ramped smoothly over a fictitious time ``tau`` in [0, 1], held at ``t = 1`` until the sheet
    is at rest, then one static Newton solve from the rested state.

    The mass is fictitious: the consistent ``mass`` (any density) scaled so
    that the lowest vibration mode about the reference state has ``ramp_periods``
    periods in the ramp, and mass-proportional damping ``c_M = 2 zeta omega_1``
    gives that mode the damping ratio ``zeta = damping_ratio``.  The ramp takes
    ``steps`` time steps; after it the run stops once the kinetic energy is below
    ``rest`` times the strain energy, or at ``tau = 1 + hold``.  The inertia term
    ``M / (beta dt^2)`` in each step's Jacobian keeps Newton inside its basin
    where a static step of the same size diverges; ``rho_inf = 0`` removes the
    stiff modes' oscillation in one step.  The final static solve makes the
    answer the static problem's own, to the solver's tolerance.  ``options``,
    ``linear_solver``, ``max_cuts`` as for :class:`TimeStepper`."""

    def __init__(self, problem, mass, steps=8, ramp_periods=1.0, damping_ratio=1.0, hold=4.0, rest=1e-3,
                 rho_inf=0.0, max_cuts=6, options=None, log=print, linear_solver="direct"):
        super().__init__(problem, mass, 1.0 / steps, 1.0 + hold, rho_inf=rho_inf, max_cuts=max_cuts,
                         options=options, log=log, linear_solver=linear_solver)
        self.ramp_periods, self.damping_ratio, self.rest = ramp_periods, damping_ratio, rest
        self._static = Newton(problem, options, linear_solver)

    def _fictitious_mass(self):
        """Scale ``M`` to put ``ramp_periods`` periods of the lowest mode in the ramp,
        and damp that mode by ``damping_ratio``."""
        self.problem.t.value = 0.0
        lowest = vibration_modes(self.problem, self.mass, count=1)
        for vector in lowest.vectors:
            vector.destroy()
        if not len(lowest.values) or lowest.values[0] <= 0.0:
            raise StepFailed("relaxation needs a supported sheet: the reference tangent has no positive lowest "
                             f"vibration mode (found omega^2 = {list(lowest.values)})")
        omega = 2.0 * np.pi * self.ramp_periods
        factor = lowest.values[0] / omega ** 2
        self.M_full.scale(factor)
        self.M.scale(factor)
        self.C = self._damping(2.0 * self.damping_ratio * omega, 0.0)
        self.log(f"  relaxation: lowest mode omega_1 = {np.sqrt(lowest.values[0]):.4g} for the given mass; "
                 f"fictitious mass x {factor:.3g} for {self.ramp_periods:g} period(s) in the ramp, damping ratio "
                 f"{self.damping_ratio:g}")

    def load_parameter(self, t: float) -> float:
        """The load ramps as ``3 tau^2 - 2 tau^3`` over ``tau`` in [0, 1] and is then
        held: the supports and loads start and stop without a jump in their rate."""
        tau = min(t, 1.0)
        return tau * tau * (3.0 - 2.0 * tau)

    def _at_rest(self, energies) -> bool:
        return energies["kinetic"][-1] <= self.rest * abs(energies["strain"][-1])

    def _finished(self, t, energies) -> bool:
        return t >= 1.0 and self._at_rest(energies) or super()._finished(t, energies)

    def run(self, on_step=None):
        """Relax, then solve the static problem at ``t = 1`` from the rested state.
        Returns the energies' time series (``t`` the fictitious time); the static
        solve's iterations are the history's last entry (``"static": True``).

        Raises :class:`solver.StepFailed` if the sheet is not at rest by the end
        of the hold, or the static solve diverges from the rested state."""
        self._fictitious_mass()
        energies = super().run(on_step=on_step)
        if not self._at_rest(energies):
            raise StepFailed(f"relaxation: not at rest at tau = {self.t:.4g} (kinetic/strain energy "
                             f"{energies['kinetic'][-1] / abs(energies['strain'][-1]):.2e} > rest = {self.rest:g}); "
                             "raise solver.relaxation.hold or the damping ratio")
        ok, its, linear_its = self._static._solve_at(1.0, self.x_n)
        if not ok:
            raise StepFailed(f"relaxation: the static solve at t = 1 diverged from the rested state ({its} its, "
                             f"SNES reason {self._static.snes.getConvergedReason()})")
        self.history.append({"t": self.t, "newton_iterations": its, "linear_iterations": linear_its,
                             "static": True})
        self.log(f"  static solve at t = 1 from the rested state: {its} Newton iterations")
        if on_step is not None:
            on_step(self.t)
        return energies

    def close(self):
        self._static.close()
        super().close()
