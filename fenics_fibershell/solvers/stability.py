"""Stability: the inertia of the tangent at a converged state, and the inf-sup
constant of a constrained discretisation.

A state where the residual vanishes may still be a saddle or a maximum of
the energy (a compressed strip held on its straight branch past buckling),
or Newton may have reached an equilibrium other than the one the load path
was meant to follow.  Sylvester's law of inertia makes the check cheap: the
number of negative pivots of an ``LDL^T`` factorisation of the symmetric
tangent equals its number of negative eigenvalues.  MUMPS reports it
(``INFOG(12)``) and its null pivots (``INFOG(28)``) after one factorisation.

The C0 interior penalty is the incomplete variant and follower pressures
are not conservative, so the tangent ``K`` is not exactly symmetric; the
check factorises its symmetric part ``(K + K^T)/2``, whose negative
eigenvalues are the directions ``v`` with ``v . K v < 0``: negative curvature
of the energy along ``v``.  Prescribed dofs have unit rows and count as
positive.  With Lagrange multipliers (e:constrainedW) the tangent is a
saddle-point matrix: a stable constrained state has exactly one negative
eigenvalue per multiplier dof.

A constraint ``g(u) = 0`` with multipliers ``q`` (e:constrainedW) is stable
only if its discrete linearisation ``B`` (``(Bu, q) = int q dg[u]``) satisfies
the inf-sup condition ``sup_u (Bu, q) / |u|_V >= beta_h |q|_Q`` with ``beta_h``
bounded below as ``h -> 0`` (Brezzi): :func:`inf_sup` measures ``beta_h``, the
smallest generalized singular value of ``B`` in the H1 norm of ``u`` and the
L2 norm of ``q``, and counts the *spurious* multiplier modes (``B^T q = 0``:
forces that do no work, so ``q`` is not determined).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import ufl
from petsc4py import PETSc

from fenics_fibershell import compat

from fenics_fibershell.solvers.solver import clear_options, set_options

# MUMPS LDL^T of a symmetric indefinite matrix.  ICNTL(13) = 1 keeps the root
# front off ScaLAPACK, which would not count its negative pivots in parallel;
# ICNTL(24) = 1 detects null pivots (a singular tangent: a bifurcation or an
# unconstrained zero-energy mode).
_FACTOR_OPTIONS = {"ksp_type": "preonly", "pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps",
                   "mat_mumps_icntl_13": 1, "mat_mumps_icntl_24": 1}


@dataclass
class Inertia:
    """Eigenvalue signs of the symmetric part of the tangent at a converged state."""
    negative: int
    zero: int
    positive: int
    expected_negative: int      # one per Lagrange-multiplier dof, else 0
    seconds: float

    @property
    def verdict(self) -> str:
        """``stable``, ``unstable`` (more negative eigenvalues than the constraints
        explain) or ``singular`` (null pivots: the check cannot decide)."""
        if self.negative > self.expected_negative:
            return "unstable"
        return "singular" if self.zero else "stable"

    def as_dict(self) -> dict:
        return {**asdict(self), "verdict": self.verdict}

    def warning(self) -> str | None:
        """One line for the log and ``result.json``, or None for a stable state."""
        if self.verdict == "stable":
            return None
        if self.verdict == "unstable":
            extra = self.negative - self.expected_negative
            return (f"the converged state is unstable: the tangent has {extra} negative eigenvalue(s) "
                    f"beyond the {self.expected_negative} of the constraints, so the energy decreases along "
                    "some direction (a buckled or bifurcated problem held on its unstable branch, or an "
                    "equilibrium off the intended path); try an imperfection or more load steps")
        return (f"the tangent at the converged state is singular ({self.zero} null pivot(s)): a bifurcation "
                "point or a zero-energy mode; stability cannot be decided")


def symmetric_part(K):
    """``(K + K^T)/2`` of an assembled PETSc matrix, as a new AIJ matrix (MUMPS's
    LDL^T takes AIJ or SBAIJ, not the tangent's block AIJ)."""
    S = K.convert("aij", PETSc.Mat())
    Kt = S.transpose(PETSc.Mat())           # a new matrix (without one petsc4py transposes in place)
    S.axpy(1.0, Kt, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    Kt.destroy()
    S.scale(0.5)
    S.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    return S


def tangent_inertia(K, expected_negative: int, comm) -> Inertia:
    """Inertia of ``(K + K^T)/2`` for an assembled PETSc tangent ``K``."""
    start = time.perf_counter()
    S = symmetric_part(K)
    ksp = PETSc.KSP().create(comm)
    prefix = f"fibershell_inertia_{id(ksp)}_"
    ksp.setOptionsPrefix(prefix)
    keys = set_options(prefix, _FACTOR_OPTIONS)
    ksp.setOperators(S)
    ksp.setFromOptions()
    ksp.setUp()
    negative, zero, positive = ksp.getPC().getFactorMatrix().getInertia()
    clear_options(keys)
    ksp.destroy(), S.destroy()
    return Inertia(int(negative), int(zero), int(positive), expected_negative, time.perf_counter() - start)



@dataclass
class InfSup:
    """Inf-sup data of the constraint block ``B`` at one state."""
    beta: float              # smallest generalized singular value above the spurious ones
    spurious: int            # multiplier modes with B^T q = 0 (sigma below 1e-6 of the largest)
    singular_values: list    # the smallest ten above the spurious ones, ascending
    displacement_dofs: int   # free (unconstrained) displacement dofs
    multiplier_dofs: int
    seconds: float

    def as_dict(self) -> dict:
        return asdict(self)


def inf_sup(problem, comm) -> InfSup:
    """Inf-sup constant of ``problem``'s multiplier constraint at its current state.

    Solves ``B K^-1 B^T q = beta^2 M q`` densely (so for study meshes, up to some
    thousand multiplier dofs) with ``K`` the H1 Gram matrix of the free
    displacement dofs and ``M`` the L2 mass matrix of the multipliers.  ``beta``
    is dimensionless on the unit parameter domain (scale ``B`` by the stiffness
    for force units).  Runs under MPI: the matrices are gathered on rank 0."""
    import scipy.linalg
    import scipy.sparse.linalg
    start = time.perf_counter()
    if not problem.q:
        raise ValueError("inf_sup needs a problem with Lagrange multipliers")
    trial, test = ufl.split(problem.trial), ufl.split(problem.test)
    dx = problem.dx
    gram = compat.compile_form((ufl.inner(ufl.grad(trial[0]), ufl.grad(test[0])) + ufl.inner(trial[0], test[0])
                                + sum(p * r for p, r in zip(trial[1:], test[1:]))) * dx)
    gram_matrix = compat.create_matrix(gram)
    compat.assemble_matrix_into(gram_matrix, [gram], [])
    if problem.strain_points is not None:       # MIP: the exact tangent at the state
        problem.strain_points.follow()
    compat.assemble_matrix_into(problem.A, problem.jacobian_forms, problem.bcs)
    J, G = compat.gather_matrix(problem.A, comm), compat.gather_matrix(gram_matrix, comm)
    gram_matrix.destroy()
    u = compat.gather_indices(compat.owned_global_dofs(problem.W, 0, problem.bcs), comm)
    q = compat.gather_indices(np.concatenate([compat.owned_global_dofs(problem.W, k + 1)
                                              for k in range(len(problem.q))]), comm)
    result = None
    if comm.rank == 0:
        B, K, M = J[q][:, u], G[u][:, u], G[q][:, q]
        KinvBt = scipy.sparse.linalg.splu(K.tocsc()).solve(B.T.toarray())
        S = B @ KinvBt
        values = scipy.linalg.eigh(0.5 * (S + S.T), M.toarray(), eigvals_only=True)
        sigma = np.sqrt(np.clip(values, 0.0, None))
        spurious = int(np.sum(sigma < 1e-6 * sigma[-1]))
        beta = float(sigma[spurious]) if spurious < len(sigma) else 0.0
        result = InfSup(beta, spurious, sigma[spurious:spurious + 10].tolist(), len(u), len(q), 0.0)
    result = comm.bcast(result, root=0)
    result.seconds = time.perf_counter() - start
    return result
