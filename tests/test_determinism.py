"""The same scene run twice on 2 ranks (docs/scaling.md, "Determinism on several ranks").

With ``linear_solver = "reproducible"`` the runs repeat to the last digit: every
Newton iterate's |F|, the results, each rank's cells and its final state.  With the
default ``"direct"`` (MUMPS distributed over the ranks) they differ from run to run
in round-off, bounded here.  Each test starts ``mpirun -n 2`` on this file twice; as a
script it runs the scenes of :data:`RUNS`, factorises one Jacobian :data:`SOLVES` times
with each solver, partitions the :data:`RECTANGLES`, and writes what it recorded to a
JSON file.
"""
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

# A stiff sheet pressed onto a plane with friction 0.3 and pulled along it by its right
# edge (tests/test_contact.py), on 16 x 16 cells: PT-Scotch split this mesh in 4 ways in
# 6 runs until it was held to one thread (compat.py).
ROUGH = {
    "title": "sheet pulled over a rough plane, 16 x 16",
    "geometry": {"mesh": "rectangle", "corners": [[0, 0], [1, 1]], "cells": [16, 16]},
    "energy": [{"term": "koiter", "E": 1e5, "nu": 0.3, "thickness": 0.01}],
    "boundary": [{"type": "displacement", "edge": "bottom", "components": {"y": 0.0}},
                 {"type": "displacement", "edge": "right", "components": {"x": "0.1*t"}}],
    "loads": {"pressure": -1.0},
    "tools": [{"name": "floor", "shape": "plane", "normal": [0, 0, 1], "position": [0, 0, 1e-4],
               "penalty": 1e4, "friction": 0.3}],
    "solver": {"steps": 4, "max_cuts": 3, "stability_check": False},
    "output": {"vtk": False, "reaction": [{"name": "Rx", "edge": "right", "component": "x"}]},
}
REPRODUCIBLE = {"solver.linear_solver": "reproducible"}
# name: (benchmark scene file or scene table, overrides).  The roll-up (8 load steps,
# 100 Newton iterations) differed with "direct" in 8 runs of 8: from the fourth |F| of its
# first step on, by 3e-11 relative; the vibration: 5 time steps of the energy-conserving scheme.
RUNS = {
    "roll": ("cantilever_roll.toml", REPRODUCIBLE),
    "roll, direct": ("cantilever_roll.toml", {}),
    "rough": (ROUGH, REPRODUCIBLE),
    "vibration": ("cantilever_vibration.toml", {**REPRODUCIBLE, "dynamics.t_end": 5 * 0.8935}),
}
# A whole run repeats with "direct" now and then (2 of 6 runs of the roll-up, quiet machine):
# the Scordelis-Lo roof's Jacobian (8 x 8 cells, P3, 1875 dofs) factorised and solved this
# many times, each by a new solver, gave 2 to 9 different solutions in each of 21 runs
# with "direct" (0.4 s), 1 with "reproducible"
SOLVES = 20
# Rectangles (cells per side) that PT-Scotch with its threads split differently in every run
# (32 x 32: 6 ways in 6 runs)
RECTANGLES = (32, 64)
RESULT_KEYS = ("status", "message", "outputs", "series", "energies", "steps", "tools",
               "newton_iterations", "linear_iterations", "step_cuts")
# "direct": the converged states of two runs differ by what the step test leaves
# (|dx| < snes_stol |x| = 1e-11 |x|) or the |F| round-off floor: measured up to 2.5e-13
# of the largest |value| of an output's series (roll-up, vibration, rough sheet), 6.5e-11
# in the drape (20 time steps with friction)
ROUND_OFF = 1e-9
# ... and a solve at that floor may take an iteration more or less (measured: 12 or 13)
ITERATIONS = 2
# The solutions of one linear system by "direct", relative to their norm: mostly 3e-15 to
# 4e-15 apart, but another summation order can give the forward error of a solve with
# another pivot order: serial against 2 ranks 8e-13 on this roof (docs/scaling.md: 2e-10
# at 7203 dofs); 1.3e-12 in 1 run of 10 on a loaded machine.
SOLVE_ROUND_OFF = 1e-9


def _sha(array) -> str:
    return hashlib.sha1(array.tobytes()).hexdigest()


def repeated_solves(comm) -> dict:
    """The Scordelis-Lo roof's first Newton system (8 x 8 cells, P3) solved :data:`SOLVES`
    times by a new ``solver.LinearSolver`` of each name: per name, per rank the hashes of
    the solutions, and the largest |dx_k - dx_0| / |dx_0|."""
    from fenics_fibershell import compat
    from fenics_fibershell.run.model import Model
    from fenics_fibershell.run.scene import load
    from fenics_fibershell.solvers import solver
    from fenics_fibershell.studies import verify
    p = Model(load(verify.BENCHMARKS / "scordelis_lo.toml"), comm, log=lambda m: None).problem
    p.compile()
    p.t.value = 1.0
    p.update_boundary_values()
    x = compat.petsc_vector(p.state).copy()
    solver.assemble_residual(p, x)
    solver.assemble_jacobian(p)
    found = {}
    for name in ("reproducible", "direct"):
        hashes, spread, first = [], 0.0, None
        for _ in range(SOLVES):
            linear = solver.LinearSolver(comm, name)
            linear.factor(p.A)
            dx = x.duplicate()
            linear.solve(p.b, dx)
            linear.close()
            hashes.append(_sha(dx.getArray(readonly=True)))
            if first is None:
                first = dx
            else:
                spread = max(spread, (dx - first).norm() / first.norm())
                dx.destroy()
        first.destroy()
        found[name] = {"hashes": comm.gather(hashes), "spread": spread}
    return found


def partitions(comm) -> dict:
    """Per rank, a hash of the cell midpoints it owns in rectangles of :data:`RECTANGLES` cells."""
    import numpy as np
    from fenics_fibershell.discretisation import geometry
    found = {}
    for n in RECTANGLES:
        mesh = geometry.rectangle(comm, [0.0, 0.0], [1.0, 1.0], [n, n])
        owned = mesh.geometry.dofmap.array.reshape(-1, 3)[:mesh.topology.index_map(2).size_local]
        found[f"{n} x {n}"] = comm.gather(_sha(np.round(mesh.geometry.x[owned].mean(axis=1), 12)))
    return found


def record(out) -> None:
    """Run :data:`RUNS` on this process's ranks; write to ``out`` (rank 0), per run, every
    Newton solve's |F| history (hex floats), the result, and per rank its owned cells
    and hashes of its mesh coordinates and final state."""
    from mpi4py import MPI
    from fenics_fibershell import compat
    from fenics_fibershell.run.scene import from_dict, load
    from fenics_fibershell.run.simulation import Simulation
    from fenics_fibershell.solvers import solver
    from fenics_fibershell.studies import verify
    comm = MPI.COMM_WORLD
    histories = []
    newton = solver.Newton._newton

    def recorded(self):
        found = newton(self)
        histories.append([float(f).hex() for f in self.snes.getConvergenceHistory()[0]])
        return found
    solver.Newton._newton = recorded
    report = {}
    for name, (scene, overrides) in RUNS.items():
        histories.clear()
        scene = (load(verify.BENCHMARKS / scene, overrides) if isinstance(scene, str)
                 else from_dict(scene, "rough.toml", overrides))
        sim = Simulation(scene, comm, log=lambda m: None)
        result = sim.run()
        p = sim.model.problem
        ranks = comm.gather({"cells": p.mesh.topology.index_map(2).size_local,
                             "coordinates": _sha(p.mesh.geometry.x),
                             "state": _sha(compat.petsc_vector(p.state).getArray(readonly=True))})
        report[name] = {"histories": list(histories), "ranks": ranks, **{k: result[k] for k in RESULT_KEYS}}
    report["solves"] = repeated_solves(comm)
    report["partitions"] = partitions(comm)
    if comm.rank == 0:
        Path(out).write_text(json.dumps(report))


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    from fenics_fibershell.studies.timing import MPIRUN, fresh_mpi_env
    runs = []
    for n in range(2):
        out = tmp_path_factory.mktemp("determinism") / f"run{n}.json"
        run = subprocess.run([*MPIRUN, "2", sys.executable, __file__, str(out)], capture_output=True,
                             text=True, timeout=600, env=fresh_mpi_env())
        assert run.returncode == 0, run.stdout + run.stderr
        runs.append(json.loads(out.read_text()))
    return runs


@pytest.mark.serial
@pytest.mark.xdist_group("determinism")     # one pair of runs, one worker
def test_reproducible_runs_repeat_to_the_last_digit(two_runs):
    """Load stepping, friction contact and time stepping with the "reproducible"
    linear solver: the same Newton iterates, results, partition and final state."""
    first, second = two_runs
    for name, (_, overrides) in RUNS.items():
        if overrides.get("solver.linear_solver") != "reproducible":
            continue
        a, b = first[name], second[name]
        assert a["status"] == "ok", (name, a["message"])
        assert a["ranks"] == b["ranks"], name             # the same cells on each rank, the same state
        assert len(a["histories"]) == len(b["histories"]) and sum(map(len, a["histories"])) > 10, name
        for k, (x, y) in enumerate(zip(a["histories"], b["histories"])):
            assert x == y, f"{name}: Newton solve {k}: |F| {x} against {y}"
        for key in RESULT_KEYS:
            assert a[key] == b[key], (name, key)
    # one system solved SOLVES times in each run: one solution (per rank, the same bits)
    solutions = {tuple(h) for run in two_runs for h in zip(*run["solves"]["reproducible"]["hashes"])}
    assert len(solutions) == 1, f"{len(solutions)} different solutions of one linear system"


@pytest.mark.serial
@pytest.mark.xdist_group("determinism")
def test_the_mesh_partition_repeats(two_runs):
    """Each rank owns the same cells of a 32 x 32 and a 64 x 64 rectangle in both runs."""
    first, second = two_runs
    assert first["partitions"] == second["partitions"]


@pytest.mark.serial
@pytest.mark.xdist_group("determinism")
def test_direct_runs_agree_to_round_off(two_runs):
    """With "direct" the roll-up's two runs take the same load steps on the same
    partition, Newton iterations within ITERATIONS per step, and every output within
    ROUND_OFF of its series' largest value; so does the "reproducible" run."""
    first, second = two_runs
    direct = first["roll, direct"], second["roll, direct"], first["roll"]
    for other in direct[1:]:
        assert other["status"] == direct[0]["status"] == "ok"
        assert [r["cells"] for r in other["ranks"]] == [r["cells"] for r in direct[0]["ranks"]]
        assert [s["t"] for s in other["steps"]] == [s["t"] for s in direct[0]["steps"]]
        assert all(abs(i - j) <= ITERATIONS for i, j in zip(other["newton_iterations"],
                                                             direct[0]["newton_iterations"]))
        for name, values in direct[0]["series"].items():
            scale = max(abs(v) for v in values) or 1.0
            assert max(abs(x - y) for x, y in zip(values, other["series"][name])) <= ROUND_OFF * scale, name
    spreads = [run["solves"]["direct"]["spread"] for run in two_runs]
    assert max(spreads) <= SOLVE_ROUND_OFF, spreads


def test_reproducible_solver_recovers_from_a_failed_factorisation():
    """The pure-bending case of tests/test_hard_cases.py with MIP, whose Newton solves
    meet a tangent MUMPS cannot factorise 5 times: PCREDUNDANT kept the failure through
    the KSP's reset, and every later solve failed too (the run stopped after t = 0.75);
    Newton gives the KSP a new PC."""
    from mpi4py import MPI
    from fenics_fibershell.run.simulation import Simulation
    from scenes import variant
    scene = variant("pure_bending.toml", {"parameters.M_max": 0.499, "solver.newton": "mip", **REPRODUCIBLE})
    result = Simulation(scene, MPI.COMM_WORLD, log=lambda m: None).run()
    assert result["status"] == "ok" and result["series"]["t"][-1] == 1.0


if __name__ == "__main__":
    record(sys.argv[1])
