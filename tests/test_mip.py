"""Newton with the strains held at the quadrature points (``solver.newton = "mip"``,
``fenics_fibershell/solvers/mip.py``): where the strains follow the state its tangent is the
exact one, it converges to the standard solution, and it needs fewer iterations on
the roll-up, serially and on 2 ranks."""
import numpy as np
import pytest
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.solvers import solver
from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import load
from fenics_fibershell.run.simulation import Simulation

comm = MPI.COMM_WORLD


def simulation(scene, newton, **overrides):
    return Simulation(load(verify.BENCHMARKS / scene, {"solver.newton": newton, **overrides}), log=lambda m: None)


def tangent_at_random_state(scene, newton):
    sim = simulation(scene, newton)
    p = sim.model.problem
    p.compile()
    x = compat.petsc_vector(p.state).copy()
    x.array[:] = 0.05 * np.random.default_rng(3 + comm.rank).standard_normal(x.array.size)
    compat.ghost_update(x)
    solver.assemble_jacobian(p, x)
    return p, p.A.copy()


@pytest.mark.parametrize("scene, measures", [
    ("pure_bending.toml", {"a_ab", "b_ab"}),                    # matrix, fibre normal bending, torsion
    ("inplane_strip_half.toml", {"a_ab", "bbar_ab"}),           # matrix, fibre stretch, in-plane bending
])
def test_mip_tangent_is_the_exact_one_where_the_strains_follow_the_state(scene, measures):
    """At ``e* = e(u)`` the MIP tangent (a) is ``dF/du``: at a random state the two
    matrices agree to round-off (measured 1.2e-15 on pure bending)."""
    standard, A = tangent_at_random_state(scene, "standard")
    mip, B = tangent_at_random_state(scene, "mip")
    names = ["a_ab", "b_ab"] + ["bbar_ab"] * len(mip.kin.fibres)
    assert {names[k] for k in mip.strain_points.measures_held} == measures
    B.axpy(-1.0, A)
    assert B.norm() <= 1e-12 * A.norm()


def test_mip_rolls_the_strip_up_in_fewer_iterations_to_the_same_circle():
    """The roll-up in 8 steps of 45 deg: standard Newton takes 11-13 iterations per
    step (101 in all).  MIP from the tangent predictor, its first metric extrapolated
    along the load path ((c) of ``mip.py``), takes 4-6 in every step (the issue's
    target is 6): 4, 4, 5, 5, 6, 5, 5, 5, measured, serially and on 2 ranks.  With the
    metric linearised along the predictor instead, the step from the half circle gave
    up after 3 and took 7 more from the last state.  The tip agrees to the solver's
    tolerance."""
    results = {newton: simulation("cantilever_roll.toml", newton).run() for newton in ("standard", "mip")}
    standard, mip = results["standard"], results["mip"]
    assert standard["status"] == mip["status"] == "ok"
    assert mip["stability"]["negative"] == 0
    for name in ("tip_u", "tip_w"):
        assert abs(mip["outputs"][name] - standard["outputs"][name]) <= 1e-7 * 10.0
    steps = mip["steps"]
    assert len(steps) == 8 and mip["step_cuts"] == 0
    assert {s["predictor"] for s in steps} == {"tangent"}
    assert max(s["newton_iterations"] for s in steps) <= 6
    assert sum(mip["newton_iterations"]) <= 0.5 * sum(standard["newton_iterations"])


def test_a_line_search_sees_the_residual_at_its_trial_points():
    """PETSc's line searches (bt, cp, l2) evaluate ``F`` at trial points into work
    vectors of their own, so the residual callback must fill the vector it is
    handed.  It once filled only the problem's own, SNES read |F| = 0 at every trial
    point, and with ``bt`` the roll-up "converged" in one iteration per step to a
    state off equilibrium (clamp moment 54.8 against 62.8, tip_u -14.5) with status
    ok.  Now the same run with ``bt`` ends at the basic line search's circle."""
    sim = simulation("cantilever_roll.toml", "standard")
    p = sim.model.problem
    p.compile()
    newton = solver.Newton(p)
    x = compat.petsc_vector(p.state).copy()
    x.array[:] = 1e-3 * np.random.default_rng(5 + comm.rank).standard_normal(x.array.size)
    compat.ghost_update(x)
    work = p.b.duplicate()
    newton.snes.computeFunction(x, work)
    assert work.norm() > 0
    work.axpy(-1.0, p.b)
    assert work.norm() == 0.0
    newton.close()
    basic = simulation("cantilever_roll.toml", "mip").run()
    bt = simulation("cantilever_roll.toml", "mip", **{"solver.options": {"snes_linesearch_type": "bt"}}).run()
    assert bt["status"] == "ok"
    for name in ("tip_u", "tip_w", "clamp_moment"):
        assert abs(bt["outputs"][name] - basic["outputs"][name]) <= 1e-7 * 10.0, name


def test_mip_keeps_a_term_that_is_no_function_of_the_strains():
    """The multiplier constraint ``q (Lambda - 1)`` sees the multipliers: its tangent
    stays the standard one, while the matrix and the angle linkage take MIP's."""
    sim = simulation("inextensible.toml", "mip")
    p = sim.model.problem
    kept = [e.name for e in p.effects if p.strain_points.uses(e) is None]
    assert kept and all(name.startswith("inextensible") for name in kept)
    assert len(kept) < len(p.effects)


def test_mip_keeps_the_standard_predictor_with_proximal_multipliers():
    """With proximal multipliers a step is two solves, the second of which raises
    ``|F|`` in its first iteration by design: a tangent-first attempt would give up
    every step (bias extension 8 x 16: 176 iterations instead of 101, measured).
    MIP there takes the standard predictor and the standard iterations."""
    scene = verify.BENCHMARKS.parent / "bias_extension" / "bias_extension.toml"
    runs = {newton: Simulation(load(scene, {"solver.newton": newton, "geometry.cells": [4, 8], "solver.steps": 4}),
                               log=lambda m: None).run() for newton in ("standard", "mip")}
    assert runs["mip"]["status"] == runs["standard"]["status"] == "ok"
    assert runs["mip"]["newton_iterations"] == runs["standard"]["newton_iterations"]
    assert abs(runs["mip"]["outputs"]["force"] / runs["standard"]["outputs"]["force"] - 1) < 1e-9
