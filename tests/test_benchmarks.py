"""The verify benchmarks as regression tests, the pure-bending convergence order,
and further regression cases (clamped plate, dead traction, in-plane strip)."""
import math

import pytest
from mpi4py import MPI

from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import load, read
from fenics_fibershell.run.simulation import Simulation
from scenes import variant as scene_variant

comm = MPI.COMM_WORLD


@pytest.mark.parametrize("case", verify.CASES, ids=lambda c: c.name)
def test_benchmark(case):
    row = verify.check_case(case, comm)
    assert row["status"] == "ok"
    assert row["rel_error"] <= case.rtol, f"{row['quantity']} at t = {row['t']}: {row['rel_error']:.2e}"


@pytest.mark.parametrize("interior_penalty, lowest, highest", [("incomplete", 1.6, 2.4), ("lagged", 2.6, 3.6)])
def test_pure_bending_p2_orders_of_both_interior_penalties(interior_penalty, lowest, highest):
    """H error of P2 on 8x4 and 16x8.  The incomplete (IIPG) edge terms converge
    at their L2 order 2 (measured 1.81: 2.3e-5, 6.6e-6); the default symmetric
    ``lagged`` ones gain by duality (measured 2.96: 6.6e-7, 8.5e-8).  Each order
    must lie in its band."""
    errors = []
    for n in (4, 8):
        scene = scene_variant("pure_bending.toml", {"geometry.cells": [2 * n, n], "discretisation.degree": 2,
                                                    "discretisation.interior_penalty": interior_penalty})
        result = Simulation(scene, comm).run()
        H = result["series"]["H"][-1]
        exact = verify.pure_bending_reference(scene, 1.0)["H"]
        errors.append(abs(H - exact) / exact)
    order = math.log(errors[0] / errors[1], 2)
    assert lowest <= order <= highest, f"errors {errors}, order {order:.2f}"


def centre_deflection(sim):
    """u_3 at the plate centre (a mesh vertex), from the owning rank."""
    import numpy as np
    from fenics_fibershell import compat
    u = sim.model.problem.displacement()
    xi = compat.dof_coordinates(u)
    at_centre = np.isclose(xi[:, 0], 0.5) & np.isclose(xi[:, 1], 0.5)
    local = u.x.array.reshape(-1, 3)[: len(xi)][at_centre, 2]
    values = comm.allgather(local.tolist())
    return next(v[0] for v in values if v)


@pytest.mark.parametrize("loads", [{}, {"loads.pressure": 0.0, "loads.body_force": [0.0, 0.0, "q*t"]}],
                         ids=["pressure", "body_force"])
def test_clamped_plate_under_pressure_and_body_force(loads):
    """Koiter energy, clamped (Nitsche) edges, follower pressure and dead body
    force against w = 0.00126532 q a^4 / D; measured 1.15% low on 8x8 P3
    (11.5% on 4x4, 0.089% on 16x16: orders 3.3, 3.7; 0.64% on 8x8 with the cell
    diameter as penalty length, whose penalty was 1.4-2 times weaker)."""
    scene = scene_variant("clamped_plate.toml", loads)
    sim = Simulation(scene, comm)
    assert sim.run()["status"] == "ok"
    D = 1.0 * 0.01 ** 3 / (12 * (1 - 0.3 ** 2))
    exact = 0.00126532 * scene["parameters"]["q"] / D
    assert abs(centre_deflection(sim) - exact) / exact < 0.015


def test_dead_edge_traction_reproduces_the_biaxial_state():
    """The biaxial scene with the right edge loaded by the dead traction F1/H
    (per reference length) instead of its displacement ends in the same state."""
    scene = load(verify.BENCHMARKS / "biaxial.toml")
    p = scene["parameters"]
    F1 = verify.biaxial_reference(scene, 1.0)["F1"]
    raw = read(verify.BENCHMARKS / "biaxial.toml")
    right = next(k for k, b in enumerate(raw["boundary"]) if b["edge"] == "right")
    F1_output = next(k for k, r in enumerate(raw["output"]["reaction"]) if r["name"] == "F1")
    scene = scene_variant("biaxial.toml", {
        f"boundary[{right}]": {"edge": "right", "type": "traction", "value": [f"{F1 / p['H']!r}*t", 0.0, 0.0]},
        f"output.reaction[{F1_output}].edge": "left",
        "output.edge_average": [{"name": "right_ux", "edge": "right", "component": "x"}]})
    result = Simulation(scene, comm).run()
    assert result["status"] == "ok"
    assert abs(result["outputs"]["right_ux"] - (p["lam_l"] - 1) * p["L"]) < 1e-9
    assert abs(result["outputs"]["F1"] + F1) / F1 < 1e-9          # the left edge holds it back


def test_inplane_bending_strip_matches_the_beam_limit():
    """In-plane couple on the fibre director and geodesic bending with a clamped
    (Nitsche) edge: the small-load tip deflection against Euler-Bernoulli with
    EI = 2 mu W^3/12 + beta_g W, within 1% (measured +0.26%; the rest is the
    second-gradient boundary layers the beam lacks)."""
    scene = load(verify.BENCHMARKS.parent / "inplane_bending_strip.toml")
    result = Simulation(scene, comm).run()
    p = scene["parameters"]
    EI = 2 * p["mu"] * p["W"] ** 3 / 12 + p["beta_g"] * p["W"]
    beam = p["M"] * p["W"] * p["Lx"] ** 2 / (2 * EI)
    assert result["status"] == "ok"
    assert abs(result["outputs"]["tip_uy"] / beam - 1) < 0.01
    # the clamp holds the applied couple: reaction moment -M W (measured 4.6e-6 off;
    # 1.0e-4 at M = 3e-4, 30 times the load, in the geometrically nonlinear range)
    assert abs(result["outputs"]["clamp_moment"] / (-p["M"] * p["W"]) - 1) < 1e-4
    # linear regime: the load curve is straight through the origin to 1e-4
    t, u = result["series"]["t"], result["series"]["tip_uy"]
    assert max(abs(ui - ti * u[-1]) for ti, ui in zip(t, u)) < 1e-4 * abs(u[-1])


def test_director_gradient_route_reproduces_nominal_inplane_bending():
    """W(a, b, bbar) with H = [[beta_g, 0], [0, 0]] (e:WEKoo) is the nominal
    beta_g/2 K_g^2 of the route W(a, b, kappa_g) (e:WEKo): the strip ends in the
    same state; H_22 (splay across the fibres) leaves a beam-like strip almost alone."""
    strip = read(verify.BENCHMARKS.parent / "inplane_bending_strip.toml")
    bending = next(k for k, e in enumerate(strip["energy"]) if e["term"] == "fibre_bending")
    beta_g = strip["parameters"]["beta_g"]

    def tip(H):
        scene = scene_variant("../inplane_bending_strip.toml", {
            f"energy[{bending}]": {"term": "director_gradient", "fibres": ["warp"], "H": H}})
        result = Simulation(scene, comm, log=lambda m: None).run()
        assert result["status"] == "ok"
        return result["outputs"]["tip_uy"]
    reference = Simulation(load(verify.BENCHMARKS.parent / "inplane_bending_strip.toml"), comm,
                           log=lambda m: None).run()["outputs"]["tip_uy"]
    assert abs(tip([[beta_g, 0.0], [0.0, 0.0]]) / reference - 1) < 1e-9
    with_splay = tip([[beta_g, 0.0], [0.0, beta_g]])
    assert 0 < 1 - with_splay / reference < 0.02
