"""Small vibrations and buckling about a state: eigenproblems of the tangent.

The inertial virtual work of the theory's weak form is ``G_in = int rho0 a . v dA``
per reference area (the momentum balance ``T^a_;a + f = rho dv/dt`` with the
director inertia neglected, as for thin shells; ``rho J = rho0`` holds by
construction because the integral is over the reference surface).  Its
bilinear form is the consistent mass matrix ``M``: :func:`mass_form`.

About an equilibrium ``x0`` with tangent ``K`` (material and geometric
stiffness, so a pre-stressed state has its stiffening built in):

* **free vibrations** ``K phi = omega^2 M phi`` (:func:`vibration_modes`);
* **linearised buckling** ``(K0 + lambda (K1 - K0)) phi = 0`` between the tangent
  ``K0`` of the reference state and ``K1`` of a loaded one: ``lambda`` is the
  load multiplier at which the tangent, extrapolated linearly in the load,
  turns singular (:func:`buckling_modes`), the onset of wrinkling.

Both are solved with SLEPc's Krylov-Schur and shift-and-invert about a target
(MUMPS LU).  Prescribed dofs have unit rows in ``K`` and zero rows in ``M``:
their eigenvalues are infinite and the shift-and-invert never finds them.  The
same holds for Lagrange multipliers, which carry no mass.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import ufl
from petsc4py import PETSc

from fenics_fibershell import compat
from fenics_fibershell.solvers.solver import assemble_jacobian, clear_options, set_options
from fenics_fibershell.solvers.stability import symmetric_part

_SHIFT_INVERT = {"st_type": "sinvert", "st_ksp_type": "preonly", "st_pc_type": "lu",
                 "st_pc_factor_mat_solver_type": "mumps", "eps_type": "krylovschur"}


def mass_form(problem, rho0):
    """``int rho0 du . v dA`` (UFL bilinear form): ``rho0`` is the areal mass density
    per reference area (mass/length^2, a number, Constant or expression of ``xi``)."""
    du = ufl.split(problem.trial)[0] if problem.q else problem.trial
    return rho0 * ufl.dot(du, problem.v) * problem.kin.reference.area_ratio * problem.dx


@dataclass
class Modes:
    """Eigenpairs of one problem: ``values`` (``omega^2`` in 1/time^2 for vibrations,
    load multipliers for buckling), ascending, and ``vectors`` (PETSc vectors of the
    whole state; for vibrations M-orthonormal)."""
    values: np.ndarray
    vectors: list
    seconds: float

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies (rad/time) of vibration modes."""
        return np.sqrt(np.maximum(self.values, 0.0))


class MassMatrix:
    """The consistent mass matrix of ``problem`` from its compiled :func:`mass_form`
    (``form``), in the sparsity pattern of the tangent ``problem.A``."""

    def __init__(self, problem, form):
        self.problem, self.form = problem, form

    @classmethod
    def of_density(cls, problem, rho0):
        """Compile :func:`mass_form` for ``rho0`` (after ``problem.compile()``)."""
        return cls(problem, compat.compile_form(mass_form(problem, rho0)))

    def assemble(self, bcs=()):
        """``M`` with the rows and columns of the dofs ``bcs`` prescribe zero."""
        # A copy of the assembled tangent, so that M has all its entries (a duplicate's
        # unset ones would be dropped) and the two add entry by entry
        if not self.problem.A.assembled:
            assemble_jacobian(self.problem)
        M = self.problem.A.copy()
        compat.assemble_matrix_into(M, [self.form], bcs, diagonal=0.0)
        return M


def symmetric_tangent(problem, x=None):
    """``(K + K^T) / 2`` at ``x`` (default: the current state), prescribed rows and
    columns identity: the lagged edge terms and follower loads make ``K`` slightly
    unsymmetric away from the reference state (:mod:`stability`)."""
    assemble_jacobian(problem, x)
    return symmetric_part(problem.A)


def _solve(A, B, count, target, hermitian, comm) -> Modes:
    from slepc4py import SLEPc
    start = time.perf_counter()
    eps = SLEPc.EPS().create(comm)
    prefix = f"fibershell_eps_{id(eps)}_"
    eps.setOptionsPrefix(prefix)
    keys = set_options(prefix, _SHIFT_INVERT)
    try:
        eps.setOperators(A, B)
        eps.setProblemType(SLEPc.EPS.ProblemType.GHEP if hermitian else SLEPc.EPS.ProblemType.GNHEP)
        eps.setDimensions(count)
        eps.setTarget(target)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_REAL if not hermitian else SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTolerances(1e-12, 200)
        eps.setFromOptions()
        eps.getST().setShift(target)
        eps.solve()
        pairs = []
        for k in range(eps.getConverged()):
            vector = A.createVecRight()
            value = eps.getEigenpair(k, vector)
            if abs(value.imag) <= 1e-8 * max(1.0, abs(value.real)) and np.isfinite(value.real):
                pairs.append((value.real, vector))
            else:
                vector.destroy()
    finally:
        clear_options(keys)
        eps.destroy()
    pairs.sort(key=lambda p: p[0])
    pairs = pairs[:count]
    return Modes(np.array([v for v, _ in pairs]), [w for _, w in pairs], time.perf_counter() - start)


def vibration_modes(problem, mass: MassMatrix, count=6, shift=0.0) -> Modes:
    """The ``count`` vibration modes about the current state with ``omega^2``
    nearest ``shift`` (1/time^2; a small negative shift finds rigid-body modes of
    an unsupported sheet, whose tangent is singular)."""
    K = symmetric_tangent(problem)
    M = mass.assemble(problem.bcs).convert("aij")        # in place: K's type, for the shifted K - sigma M
    try:
        return _solve(K, M, count, shift, True, problem.mesh.comm)
    finally:
        K.destroy()
        M.destroy()


def buckling_modes(problem, reference_state, loaded_state, count=4) -> Modes:
    """Load multipliers ``lambda`` with ``(K0 + lambda (K1 - K0)) phi = 0``, the
    ``count`` smallest positive ones: ``K0`` is the tangent at ``reference_state``
    and load ``t = 0``, ``K1`` at ``loaded_state`` and ``t = 1`` (PETSc vectors), so
    ``lambda`` multiplies the load of the scene's whole path.  Leaves the problem
    at ``loaded_state`` and ``t = 1``."""
    problem.t.value = 0.0
    K0 = symmetric_tangent(problem, reference_state)
    problem.t.value = 1.0
    K1 = symmetric_tangent(problem, loaded_state)
    K1.axpy(-1.0, K0, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
    K1.scale(-1.0)                  # K0 phi = lambda (K0 - K1) phi
    compat.zero_rows(K1, compat.bc_dofs(problem.W, problem.bcs), columns=True)
    try:
        modes = _solve(K0, K1, 2 * count, 0.0, False, problem.mesh.comm)
    finally:
        K0.destroy()
        K1.destroy()
    keep = [k for k, v in enumerate(modes.values) if v > 0][:count]
    for k, w in enumerate(modes.vectors):
        if k not in keep:
            w.destroy()
    return Modes(modes.values[keep], [modes.vectors[k] for k in keep], modes.seconds)
