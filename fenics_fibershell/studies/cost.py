"""``fibershell bench cost``: where the time of one Newton iteration goes.

One Newton iteration (:func:`solver.newton_iteration`: assemble ``F`` and ``J``,
refactorise, solve) of a scene at ``t = 1``, taken apart with a stopwatch:

- the **kernels** of each form (a kernel group of effects,
  :meth:`problem.ShellProblem.kernel_group`), by integral type (cells, interior facets,
  boundary edges): each part of the Jacobian is compiled and assembled alone,
  less the same loop with a stand-in kernel that does almost nothing (a
  one-point mass form of that integral type);
- the **matrix insertion**: that stand-in loop (element matrices of the same
  size, added into the same PETSc matrix);
- the residual, by form (its insertion is a vector add);
- the **linear solve**: MUMPS's numeric refactorisation and the solve; and for
  scale one full LU factorisation (analysis + numeric).

The parts are checked to add up to the Jacobian the solver assembles (the
relative norm of the difference is reported).  Every time is the best of three.
Writes ``cost.json`` and ``summary.md``; docs/cost.md holds the tables of one run.
"""
from __future__ import annotations

import datetime
import json
import time
from pathlib import Path

import basix
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.run import postprocess
from fenics_fibershell.solvers import solver
from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import load
from fenics_fibershell.studies.timing import clock, machine, newton_iteration_cost

# scene (relative to demos/benchmarks) -> its meshes' cells: about 1e4 and 5e4 dofs
# (Koiter P3, full model P2), and the bias-extension study's finest mesh (P2 with P1
# multipliers, 32837 dofs: a mixed space, AIJ)
SCENES = {"scordelis_lo.toml": ((19, 19), (43, 43)), "full_model.toml": ((29, 29), (64, 64)),
          "../bias_extension/bias_extension.toml": ((24, 48),)}
QUICK = {"scordelis_lo.toml": ((4, 4),), "full_model.toml": ((4, 4),)}
INTEGRALS = {"cell": ("cells", basix.CellType.triangle), "interior_facet": ("interior facets", basix.CellType.interval),
             "exterior_facet": ("boundary edges", basix.CellType.interval)}


def by_integral_type(form) -> dict:
    """The integrals of a UFL form grouped into one form per integral type."""
    groups = {}
    for integral in form.integrals():
        groups.setdefault(integral.integral_type(), []).append(integral)
    return {kind: ufl.Form(integrals) for kind, integrals in groups.items()}


def insertion_stand_in(form):
    """``form``'s integrals (same type, edges, arguments, element matrices) with the
    integrand ``trial . test`` (averaged on interior facets, coupling both cells) on
    one quadrature point: the assembly loop and matrix insertion without the physics."""
    test, trial = sorted(form.arguments(), key=lambda argument: argument.number())

    def integrand(kind):
        return ufl.inner(ufl.avg(trial), ufl.avg(test)) if kind == "interior_facet" else ufl.inner(trial, test)
    return ufl.Form([i.reconstruct(integrand=integrand(i.integral_type()), metadata={"quadrature_degree": 0})
                     for i in form.integrals()])


def quadrature_points(form) -> str:
    """Quadrature points per cell or edge of each integral of ``form`` (its degrees
    as FFCx estimates them where the form sets none)."""
    from ufl.algorithms import compute_form_data
    data = compute_form_data(form, do_apply_function_pullbacks=True, do_apply_integral_scaling=True,
                             do_apply_geometry_lowering=True, preserve_geometry_types=(ufl.classes.Jacobian,),
                             do_apply_restrictions=True, do_append_everywhere_integrals=False)
    points = set()
    for integral_data in data.integral_data:
        cell = INTEGRALS[integral_data.integral_type][1]
        for integral in integral_data.integrals:
            degree = integral.metadata()["estimated_polynomial_degree"]
            degree = integral.metadata().get("quadrature_degree", degree)
            points.add(basix.make_quadrature(cell, degree)[0].shape[0])
    return "/".join(str(n) for n in sorted(points))


def profile(scene_name, cells, log=print) -> dict:
    """One Newton iteration of ``demos/benchmarks/<scene_name>`` on ``cells``
    (the scene's degree) at ``t = 1``, taken apart (see the module docstring)."""
    from fenics_fibershell.run.simulation import Simulation
    sim = Simulation(load(verify.BENCHMARKS / scene_name, {"geometry.cells": list(cells)}), log=lambda m: None)
    p = sim.model.problem
    row = {"scene": scene_name, "cells": list(cells), **newton_iteration_cost(p)}
    x = compat.petsc_vector(p.state)
    row["jacobian_s"] = clock(lambda: solver.assemble_jacobian(p, x))
    row["residual_s"] = clock(lambda: solver.assemble_residual(p, x))
    compat.assemble_matrix_into(p.A, p.jacobian_forms, p.bcs, diagonal=0.0)
    whole, covered = p.A.copy(), p.A.copy()
    covered.zeroEntries()
    b = p.b.duplicate()
    parts = []
    for name, F, J in p.grouped_forms():
        if J is None:
            continue
        residuals = by_integral_type(F)
        for kind, part in by_integral_type(J).items():
            jacobian, stand_in, residual = (compat.compile_expanded(f) for f in
                                            (part, insertion_stand_in(part), residuals[kind]))
            alone = clock(lambda: compat.assemble_matrix_into(p.A, [jacobian], p.bcs, diagonal=0.0))
            covered.axpy(1.0, p.A)
            insertion = clock(lambda: compat.assemble_matrix_into(p.A, [stand_in], p.bcs, diagonal=0.0))
            parts.append({"effect": name, "integral": INTEGRALS[kind][0], "points": quadrature_points(part),
                          "jacobian_alone_s": alone, "insertion_s": insertion,
                          "kernel_s": max(alone - insertion, 0.0),
                          "residual_s": clock(lambda: compat.assemble_vector_into(b, [residual]))})
    b.destroy()
    covered.axpy(-1.0, whole)
    row["parts_cover_jacobian"] = covered.norm() / whole.norm()
    covered.destroy()
    whole.destroy()
    row["parts"] = parts
    row["kernels_s"] = sum(q["kernel_s"] for q in parts)
    row["kernels_by_integral_s"] = {label: sum(q["kernel_s"] for q in parts if q["integral"] == label)
                                    for label, _ in INTEGRALS.values()}
    row["insertion_s"] = sum(q["insertion_s"] for q in parts)
    log(f"cost {scene_name} {row['dofs']} dofs: iteration {row['iteration_s']:.3f} s = "
        f"{row['iteration_over_lu']:.2f} LU; J {row['jacobian_s']:.3f} s (kernels {row['kernels_s']:.3f} s, "
        f"insertion {row['insertion_s']:.3f} s), F {row['residual_s']:.3f} s, "
        f"refactorisation + solve {row['refactor_solve_s']:.3f} s")
    return row


def summary_markdown(doc) -> str:
    """The two tables of docs/cost.md: the iteration against the LU, and its parts."""
    lines = [f"`{doc['command']}`, {doc['date']}, {doc['machine']}, serial, best of three.", "",
             "| scene | degree | dofs | Newton iteration | = LU x | assemble J | J kernels: cells / interior facets "
             "/ boundary | J insertion | assemble F | refactorisation + solve | one LU | parts against J |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        kernels = " / ".join(f"{v:.3f}" for v in r["kernels_by_integral_s"].values())
        lines.append(f"| {r['scene']} | {r['degree']} | {r['dofs']} | {r['iteration_s']:.3f} s | "
                     f"{r['iteration_over_lu']:.2f} | {r['jacobian_s']:.3f} s | {kernels} s | "
                     f"{r['insertion_s']:.3f} s | {r['residual_s']:.3f} s | {r['refactor_solve_s']:.3f} s | "
                     f"{r['lu_s']:.3f} s | {r['parts_cover_jacobian']:.1e} |")
    for r in doc["rows"]:
        lines += ["", f"**{r['scene']}, {r['dofs']} dofs**: each part of the Jacobian assembled alone", "",
                  "| effects (one form) | integral | quadrature points | J alone | insertion (stand-in) | kernel | F alone |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {q['effect']} | {q['integral']} | {q['points']} | {q['jacobian_alone_s']:.4f} s | "
                  f"{q['insertion_s']:.4f} s | {q['kernel_s']:.4f} s | {q['residual_s']:.4f} s |" for q in r["parts"]]
    return "\n".join(lines) + "\n"


def study(out: Path, quick=False, log=print, scenes=None) -> dict:
    """Profile every scene of ``scenes`` (``{scene file: (cells, ...)}``, each ``cells``
    a mesh's ``geometry.cells``; default :data:`SCENES`, or :data:`QUICK` with
    ``quick``); write ``cost.json`` and ``summary.md`` to ``out`` (replaced whole)."""
    started = time.perf_counter()
    scenes = scenes or (QUICK if quick else SCENES)
    rows = [profile(scene, cells, log) for scene, meshes in scenes.items() for cells in meshes]
    doc = {"date": datetime.date.today().isoformat(), "machine": machine(),
           "command": "fibershell bench cost" + (" --quick" if quick else ""), "rows": rows,
           "wall_s": time.perf_counter() - started}
    with postprocess.atomic_directory(out, MPI.COMM_SELF) as staging:
        (staging / "cost.json").write_text(json.dumps(doc, indent=1))
        (staging / "summary.md").write_text(summary_markdown(doc))
    return doc
