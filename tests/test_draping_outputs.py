"""The draping outputs of ``fibershell run`` (fenics_fibershell/run/draping.py)
against a homogeneous state known in closed form: the uniaxial benchmark, an
L x H sheet with fibres along its diagonals, stretched (or compressed) to
lam_l L along x with its top edge free, contracts to lam_h H (ERRATA item 2).
Every sample then has the same shear angle

    gamma = 2 atan(H / L) - 2 atan(lam_h H / (lam_l L)),

the outline moves by (lam_l - 1) L on the right edge and (lam_h - 1) H on the top,
and the membrane stress is uniaxial: its principal values are 0 and the Kirchhoff
stress lam_l P_11 = lam_l F1 / H (F1 the edge force, e:eg4_sol)."""
import csv
import math

import pytest
from mpi4py import MPI

from fenics_fibershell.studies import verify
from fenics_fibershell.run.simulation import run_scene

comm = MPI.COMM_WORLD


def shared(tmp_path):
    return type(tmp_path)(comm.bcast(str(tmp_path), root=0))


@pytest.mark.parametrize("lam_l", [1.3, 0.9], ids=["stretched", "compressed"])
def test_draping_outputs_of_a_homogeneous_sheet(tmp_path, lam_l):
    out = shared(tmp_path) / "run"
    result = run_scene(verify.BENCHMARKS / "uniaxial.toml", out, comm, log=lambda m: None,
                       overrides={"parameters.lam_l": lam_l})
    assert result["status"] == "ok"
    scene = {"parameters": {"L": 2.0, "H": 1.0, "lam_l": lam_l}, "energy": result["scene"]["energy"]}
    exact = verify.uniaxial_reference(scene, 1.0)
    L, H = 2.0, 1.0
    lam_h = 1 + exact["top_uy"] / H
    drape = result["draping"]

    gamma = math.degrees(2 * math.atan(H / L) - 2 * math.atan(lam_h * H / (lam_l * L)))
    shear = drape["shear_deg"]["warp,weft"]
    assert shear["min"] == pytest.approx(gamma, rel=1e-8) and shear["max"] == pytest.approx(gamma, rel=1e-8)
    assert drape["largest_shear"]["angle_deg"] == pytest.approx(gamma, rel=1e-8)
    assert (gamma > 0) == (lam_l > 1)           # stretched along x, the diagonals close

    edges = drape["draw_in"]["per_edge"]
    for name, expected in (("right", -(lam_l - 1) * L), ("top", -(lam_h - 1) * H), ("left", 0.0), ("bottom", 0.0)):
        for key in ("min", "max", "mean"):
            assert edges[name][key] == pytest.approx(expected, rel=1e-8, abs=1e-12), (name, key)
    assert drape["draw_in"]["loops"] == 1 and drape["draw_in"]["length"] == pytest.approx(2 * (L + H), rel=1e-12)

    kirchhoff = lam_l * exact["F1"] / H
    wrinkling = drape["wrinkling"]
    assert wrinkling["largest_principal_magnitude"] == pytest.approx(abs(kirchhoff), rel=1e-8)
    if lam_l > 1:
        assert abs(wrinkling["min_membrane_stress"]) < 1e-10 * kirchhoff
        assert wrinkling["compressed_area_fraction"] == 0.0
    else:
        assert wrinkling["min_membrane_stress"] == pytest.approx(kirchhoff, rel=1e-8)
        assert wrinkling["compressed_area_fraction"] == pytest.approx(1.0, rel=1e-12)

    assert (out / "draping.png").stat().st_size > 0
    if comm.rank == 0:
        rows = list(csv.DictReader((out / "outline.csv").open()))
        assert rows[0]["xi_1"] == rows[-1]["xi_1"] and rows[0]["xi_2"] == rows[-1]["xi_2"], "a closed loop"
        right = [r for r in rows if r["edge"] == "right"]
        assert right and all(float(r["x"]) == pytest.approx(lam_l * L, rel=1e-9) for r in right)


def test_a_scene_with_one_family_has_no_draping_report(tmp_path):
    out = shared(tmp_path) / "run"
    result = run_scene(verify.BENCHMARKS / "inplane_strip_half.toml", out, comm, log=lambda m: None,
                       overrides={"output.vtk": False})
    assert result["draping"] is None
    assert not (out / "draping.png").exists() and not (out / "outline.csv").exists()
