"""Stability of a converged state: the inertia of the tangent.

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
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from petsc4py import PETSc

from .solver import clear_options, set_options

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


def tangent_inertia(K, expected_negative: int, comm) -> Inertia:
    """Inertia of ``(K + K^T)/2`` for an assembled PETSc tangent ``K``."""
    start = time.perf_counter()
    S = K.copy()
    Kt = K.transpose(PETSc.Mat())           # a new matrix (without one petsc4py transposes in place)
    S.axpy(1.0, Kt, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
    S.scale(0.5)
    S.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    ksp = PETSc.KSP().create(comm)
    prefix = f"fibershell_inertia_{id(ksp)}_"
    ksp.setOptionsPrefix(prefix)
    keys = set_options(prefix, _FACTOR_OPTIONS)
    ksp.setOperators(S)
    ksp.setFromOptions()
    ksp.setUp()
    negative, zero, positive = ksp.getPC().getFactorMatrix().getInertia()
    clear_options(keys)
    ksp.destroy(), S.destroy(), Kt.destroy()
    return Inertia(int(negative), int(zero), int(positive), expected_negative, time.perf_counter() - start)

