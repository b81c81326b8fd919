"""Hard cases stay numerically stable: stiff fibres, fibres that buckle in
compression, a strip rolled into a full circle, a load step too large for
Newton, a moment close to the limit load, and the bias-extension test."""

import numpy as np
import pytest
from mpi4py import MPI

from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import load
from fenics_fibershell.run.simulation import Simulation
from scenes import demo_module, variant

comm = MPI.COMM_WORLD
quiet = dict(log=lambda m: None)


@pytest.mark.parametrize("ratio", [1e2, 1e4, 1e6])
def test_stiff_fibres_converge_to_the_exact_biaxial_forces(tmp_path, ratio):
    """eps_L / mu up to 1e6: Newton converges at every step in at most 8
    iterations and the reactions still match (e:eg4_sol) to 1e-7 (the
    homogeneous state is nearly exact from the tangent predictor)."""
    scene = variant("biaxial.toml", {"energy[1].eps_L": ratio})
    result = Simulation(scene, comm, **quiet).run()
    assert result["status"] == "ok" and max(result["newton_iterations"]) <= 8
    for k, t in enumerate(result["series"]["t"][1:], start=1):
        ref = verify.biaxial_reference(scene, t)
        for name in ("F1", "F2"):
            assert abs(result["series"][name][k] / ref[name] - 1) < 1e-7, (name, t)


@pytest.mark.parametrize("compression", [True, False])
def test_fibres_switched_off_in_compression(tmp_path, compression):
    """Warp along x stretched to 1.3, weft along y compressed to 0.9; the weft's
    energy is off for Lambda < 1 when compression = false (a kink in W at
    Lambda = 1, crossed at the first step).  Reactions from the energy:
    F1 = H [mu (l - 1/l) + eps_L/2 (l^2 - 1) l], F2 = L [mu (h - 1/h) + c eps_L/2 (h^2 - 1) h],
    c = 1 with compression, 0 without."""
    scene = variant("biaxial.toml", {"fibres[0].direction": [1.0, 0.0], "fibres[1].direction": [0.0, 1.0],
                                     "parameters.lam_h": 0.9, "energy[1].compression": compression})
    result = Simulation(scene, comm, **quiet).run()
    assert result["status"] == "ok"
    p, mu, eps_L = scene["parameters"], scene["energy"][0]["mu"], scene["energy"][1]["eps_L"]
    for k, t in enumerate(result["series"]["t"][1:], start=1):
        l, h = 1 + (p["lam_l"] - 1) * t, 1 + (p["lam_h"] - 1) * t
        F1 = p["H"] * (mu * (l - 1 / l) + eps_L / 2 * (l * l - 1) * l)
        F2 = p["L"] * (mu * (h - 1 / h) + compression * eps_L / 2 * (h * h - 1) * h)
        assert abs(result["series"]["F1"][k] / F1 - 1) < 1e-9
        assert abs(result["series"]["F2"][k] / F2 - 1) < 1e-9


def test_cantilever_rolls_into_a_full_circle_in_eight_steps():
    """Sze, Liu & Lo's end-moment cantilever (Koiter, P3, 16 x 1 cells): 45 degrees
    of rotation per step; the tip follows the exact Koiter solution to 5e-4 L at
    every step (measured 3.7e-4 L, at t = 1) and the clamp holds the applied couple
    M_max t b to 1e-4 (measured 5e-6)."""
    scene = load(verify.BENCHMARKS / "cantilever_roll.toml")
    result = Simulation(scene, comm, **quiet).run()
    assert result["status"] == "ok" and len(result["steps"]) == 8
    s, M_max = result["series"], scene["parameters"]["M_max"]
    for k, t in enumerate(s["t"][1:], start=1):
        exact = verify.cantilever_roll_reference(scene, t)
        assert abs(s["tip_u"][k] - exact["tip_u"]) < 5e-3 and abs(s["tip_w"][k] - exact["tip_w"]) < 5e-3, t
        assert abs(s["clamp_moment"][k] / (M_max * t) - 1) < 1e-4, t


def test_one_step_too_large_is_recovered_by_step_cutting(tmp_path):
    """The full circle asked for in one step: Newton diverges, the step is halved
    and the run ends at the same state, within 5e-3 of the exact Koiter tip."""
    scene = variant("cantilever_roll.toml", {"solver.steps": 1})
    result = Simulation(scene, comm, **quiet).run()
    assert result["status"] == "ok" and len(result["steps"]) > 1
    exact = verify.cantilever_roll_reference(scene, 1.0)
    assert abs(result["outputs"]["tip_u"] - exact["tip_u"]) < 5e-3
    assert abs(result["outputs"]["tip_w"] - exact["tip_w"]) < 5e-3


def test_step_cutting_stays_bounded_when_tiny_steps_converge(tmp_path):
    """The strip under 60 times the demo's large couple: Newton fails near t = 0.39.
    Tiny steps there "converge" in 0 iterations (|F| already below atol), which
    once reset the cut counter so that the step shrank to 1e-17 and the stepper
    divided by zero; the smallest step is now 1/steps / 2^max_cuts, so the run
    must fail cleanly, past t = 0.3 (last converged t = 0.3789, measured 2026-12-18)."""
    scene = variant("../inplane_bending_strip.toml", {"parameters.M": 0.05})
    result = Simulation(scene, comm, **quiet).run()
    assert result["status"] == "failed" and "step cuts" in result["message"]
    assert 0.3 < result["series"]["t"][-1] < 1.0


@pytest.mark.parametrize("newton", ["standard", "mip"])
def test_pure_bending_close_to_the_limit_moment(tmp_path, newton):
    """M_ext^2 = 0.996 mu beta / 4: lam_l = sqrt(1/2 + sqrt(1/4 - M^2/(mu beta)))
    is near its fold at 1/sqrt(2), where d lam_l / d M is unbounded.  Newton
    converges with step cutting; the mesh error is amplified (measured H 4.8e-4,
    lam_l 1.5e-4, against 4.4e-6 at M^2 = 0.36 mu beta / 4).  With MIP an iterate
    of the step to t = 1 holds a metric with det a* = -116, its tangent is not
    finite and MUMPS fails; MUMPS kept that error and PETSc skipped every later
    factorisation, so every cut step failed in 0 iterations (the run ended at
    t = 0.754).  The solver now resets its KSP after a failed linear solve."""
    scene = variant("pure_bending.toml", {"parameters.M_max": 0.499, "solver.newton": newton})
    result = Simulation(scene, comm, **quiet).run()
    assert result["status"] == "ok"
    ref = verify.pure_bending_reference(scene, 1.0)
    assert abs(result["outputs"]["H"] / ref["H"] - 1) < 1e-3
    assert abs(result["outputs"]["lam_l"] / ref["lam_l"] - 1) < 3e-4


@pytest.fixture(scope="module")
def bias_runs():
    """Bias extension to gamma = 39.7 degrees (pin-jointed net), inextensible
    fibres (P1 multipliers, the scene's augmentation r = 1e4 eps_a): with in-plane
    bending on 8 x 16 cells, without it on 8 x 16 and 16 x 32."""
    study = demo_module("bias_extension/study.py")
    return study, {(beta, cells): study.run_case(cells, beta)[0] for beta, cells in ((1e-4, 8), (0.0, 8), (0.0, 16))}


@pytest.mark.xdist_group("bias_runs")      # one set of runs, one worker
def test_bias_extension_converges_at_every_step_without_nan(bias_runs):
    _, runs = bias_runs
    for key, r in runs.items():
        assert r["status"] == "ok" and r["finite"], key
        # the angle energy stiffens with the shear: the force grows along the whole path
        assert all(np.isfinite(r["force"])) and np.all(np.diff(r["force"]) > 0), (key, r["force"])
        if key[0] == 0.0:                       # not a single failed Newton attempt
            assert len(r["steps"]) == 16, (key, r["steps"])


@pytest.mark.xdist_group("bias_runs")      # one set of runs, one worker
def test_bias_extension_with_stiff_extensible_fibres(bias_runs):
    """eps_L / eps_a = 1e4 instead of the constraint, no in-plane bending: Newton
    converges at every step without a cut, the three zones form, and the central
    zone follows the pin-jointed net already on 8 x 16 cells (at the end, measured
    39.25 degrees, 1.1% low; 38.91 on 24 x 48).  The multiplier version is stiffer
    on coarse meshes (35.40 degrees on 8 x 16) and approaches the net at first order."""
    study, _ = bias_runs
    stiff, _ = study.run_case(8, 0.0, stiff=True)
    assert stiff["status"] == "ok" and stiff["finite"] and len(stiff["steps"]) == 16
    z = {k: abs(v) for k, v in stiff["zones"].items()}
    assert abs(z["B"] / z["A"] - 0.5) < 0.02 and z["C"] < 0.02 * z["A"]
    assert abs(z["A"] / study.pin_jointed_shear(0.28) - 1) < 0.03
    # and along the whole load path, 0 to 40 degrees (measured 0.4% to 1.1% low)
    for step in stiff["zones_along_path"]:
        assert abs(abs(step["A"]) / step["pin_jointed"] - 1) < 0.02, step


@pytest.mark.xdist_group("bias_runs")      # one set of runs, one worker
def test_bias_extension_three_zones_and_the_pin_jointed_net(bias_runs):
    """Zones A, B, C shear by gamma, gamma/2 and 0.  Without in-plane bending the
    crossed cells' edges run along the zone boundaries, the net lies in the
    discrete space and the augmented constraint finds it: zone A 0.085% and 0.17%
    below the net's 39.67 degrees on 8 x 16 and 16 x 32 (the error is set by r,
    not h: docs/hard-cases.md), B / A = 0.49996 and 0.50023, the force the same to
    0.1%, and no fibre stretched by more than 6.9e-4 (the plain multiplier: 35.40
    degrees on 8 x 16, fibres stretched by up to 62%).  With beta_g = 1e-4 zone A
    shears more than the net (48.97 degrees): see test_bias_extension_transition_width."""
    study, runs = bias_runs
    net = study.pin_jointed_shear(0.28)
    for (beta, cells), r in runs.items():
        z = {k: abs(v) for k, v in r["zones"].items()}
        assert abs(z["B"] / z["A"] - 0.5) < 2e-3, (beta, cells, z)
        assert z["C"] < 0.05, (beta, cells, z)
    coarse, fine = runs[(0.0, 8)], runs[(0.0, 16)]
    assert abs(abs(coarse["zones"]["A"]) / net - 1) < 2e-3
    assert abs(abs(fine["zones"]["A"]) / net - 1) < 5e-3
    assert abs(fine["force"][-1] / coarse["force"][-1] - 1) < 5e-3
    for r in (coarse, fine):
        assert max(z["max"] for z in r["stretch"].values()) < 1e-3, r["stretch"]


@pytest.mark.xdist_group("bias_runs")      # one set of runs, one worker
def test_bias_extension_transition_width(bias_runs):
    """In-plane bending beta_g = 1e-4 gives the A-B boundary a width of its own,
    0.225 of the sheet width on 8 x 16 (0.19 and 0.18 on 12 x 24 and 16 x 32,
    docs/hard-cases.md); without it the boundary is a kink on a mesh line,
    narrower than a cell (0.0244 = 0.20 h, 0.0085 = 0.14 h)."""
    _, runs = bias_runs
    assert 0.17 < runs[(1e-4, 8)]["width"] < 0.25
    for cells in (8, 16):
        assert runs[(0.0, cells)]["width"] < 0.25 / cells
