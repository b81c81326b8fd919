"""The draping demo's physics on its quick variant (demos/draping/drape.py --quick:
a quarter 0/90 blank on 4 x 4 crossed P2 cells, punch travel 0.3 R_p, 20 steps),
serially and on 2 ranks.  The demo's full runs and their figures: docs/draping.md."""
import numpy as np
import pytest
from scenes import demo_module

pytestmark = pytest.mark.xdist_group("drape_quick")      # one drape, one worker


@pytest.fixture(scope="module")
def quick():
    demo = demo_module("draping/drape.py")
    return demo.run_case("0-90", demo.CASES["0-90"], demo.QUICK)


def test_the_drape_runs_with_bounded_cuts_and_small_penetration(quick):
    row, _ = quick
    assert row["status"] == "ok", row["message"]
    assert row["step_cuts"] <= 2 and max(row["newton_iterations"]) <= 30, (row["step_cuts"], row["newton_iterations"])
    # issue 17's target: under 0.1% of the punch radius
    assert 0.0 <= row["max_penetration_per_punch_radius"] < 1e-3
    assert row["punch_force"][-1] > 0.0 and row["draw_in_edge"] > 0.0


def test_tools_balance_the_punch(quick):
    """Nearly quasi-static: the tools' vertical forces on the sheet cancel but for
    its inertia and mass damping, rho0 (a + c_M v) A ~ 1e-4 x 10 x 0.3 x 1 = 3e-4
    against a punch force 0.2 (measured: sum 5.9e-4, 3.0e-3 of the punch's)."""
    row, _ = quick
    vertical = [tool["force"][2] for tool in row["tools"].values()]
    assert abs(sum(vertical)) < 1e-2 * abs(row["tools"]["punch"]["force"][2]), vertical


def test_a_0_90_drape_is_symmetric_about_the_diagonal(quick):
    """Warp and weft have the same properties and the crossed mesh is symmetric
    about x = y, so the shear angle at (a, b) equals that at (b, a); the sampling
    lattice maps onto itself under the reflection."""
    _, f = quick
    xi, gamma = f["xi"], f["gamma"]
    mirrored = xi[:, ::-1]
    order = np.lexsort(np.round(xi, 9).T)
    mirror_order = np.lexsort(np.round(mirrored, 9).T)
    assert np.allclose(xi[order], mirrored[mirror_order], atol=1e-9)
    assert np.max(np.abs(gamma[order] - gamma[mirror_order])) < 1e-6      # degrees; measured 4e-13


def test_the_draping_report_agrees_with_the_scene_and_the_symmetry(quick):
    """The report of any forming run (run/draping.py) against quantities computed
    otherwise: the right edge's largest draw-in is the scene's point output -u_x at
    the mid-edge (L, 0); the 0/90 drape draws the right and the top edge in alike
    (the diagonal symmetry); the largest shear is the demo's sampled maximum."""
    row, f = quick
    edges = row["draping"]["draw_in"]["per_edge"]
    assert edges["right"]["max"] == pytest.approx(row["draw_in_edge"], rel=1e-9)
    for key in ("max", "min", "mean"):
        assert edges["right"][key] == pytest.approx(edges["top"][key], rel=1e-6), key
    assert edges["left"]["max"] == edges["bottom"]["max"] == 0.0          # symmetry edges
    assert row["draping"]["largest_shear"]["angle_deg"] == pytest.approx(float(np.max(np.abs(f["gamma"]))), rel=1e-12)


def test_on_the_punch_the_fabric_shears_like_the_pin_jointed_net(quick):
    """Nearly inextensible fibres, shear stiffness 1e-4 of theirs, frictionless punch:
    the kinematic net is the limit.  On 4 x 4 cells (26 samples on the punch) the
    mean difference is -0.23 degrees and the largest 1.24 (shear up to 5.7 degrees);
    8 x 8 cells at the full travel: docs/draping.md."""
    row, _ = quick
    f = row["fishnet"]
    assert f["samples_on_punch"] >= 10
    assert abs(f["mean_difference_deg"]) < 0.5 and f["max_abs_difference_deg"] < 2.0, f


@pytest.mark.serial        # 2 ranks: the mesh tools in tests/test_mesh_tools.py, this drape in docs/contact.md
def test_the_drape_over_meshed_tools_approaches_the_analytic_one():
    """The punch and the filleted die as gmsh triangulations (edge and grid spacing
    0.1, meshes/hemisphere_tools.py; the holder analytic) against the analytic tools
    with the die's friction on the fillet too (the meshed die has one friction).
    Measured: largest shear 4.88 against 5.53 deg, punch force 0.2092 against
    0.2194 (-4.7%, after 5 step cuts); at h = 0.025: 5.52 deg and -0.97%; at the
    flagship's scale with h = 0.0125 within 0.1 deg and 0.92% (docs/contact.md)."""
    demo = demo_module("draping/drape.py")
    analytic, _ = demo.run_case("0-90", {**demo.CASES["0-90"], "fillet_friction": True}, demo.QUICK)
    row, _ = demo.run_case("0-90", {**demo.CASES["0-90"], "tool_mesh": 0.1}, demo.QUICK)
    assert row["status"] == "ok", row["message"]
    assert abs(row["shear_max_deg"] - analytic["shear_max_deg"]) < 1.0
    assert abs(row["punch_force"][-1] / analytic["punch_force"][-1] - 1) < 0.08
    assert row["timings_s"]["tool_distance"] > 0 and set(row["tools"]) == {"punch", "die", "holder"}
    assert row["max_penetration_per_punch_radius"] < 3e-3          # the facets' chord, 0.1^2 / 8 = 1.3e-3
