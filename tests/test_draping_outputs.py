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


RING = """
title = "Two-family annulus expanded homogeneously: its curved rims drawn in exactly"
[geometry]
mesh = "gmsh:annulus"
options = { inner_radius = 1.5, outer_radius = 3.0, angle = 1.5707963267948966, h = 0.3 }
edges = ["inner", "outer", "start", "end"]
[discretisation]
in_plane = true
[[fibres]]
name = "circ"
direction = ["-y", "x"]
[[fibres]]
name = "radial"
direction = ["x", "y"]
[[energy]]
term = "matrix"
mu = 0.5
[[energy]]
term = "fibre_stretch"
fibres = ["circ", "radial"]
eps_L = 4.0
[[boundary]]
edge = "inner"
type = "displacement"
components = { x = "0.2*x*t", y = "0.2*y*t" }
[[boundary]]
edge = "outer"
type = "displacement"
components = { x = "0.2*x*t", y = "0.2*y*t" }
[[boundary]]
edge = "start"
type = "symmetry"
component = "y"
[[boundary]]
edge = "end"
type = "symmetry"
component = "x"
[solver]
steps = 1
"""


def test_curved_rims_are_drawn_in_along_their_own_normal(tmp_path):
    """A quarter annulus 1.5 <= R <= 3 (second-order gmsh cells) with circumferential
    and radial fibres of equal stiffness expands homogeneously by lam = 1.2 (their
    stresses add to an isotropic one, so the state is the equilibrium): every point
    of the rims moves along its own normal, the outer rim by -(lam - 1) R_o, the inner
    by +(lam - 1) R_i (the hole widens into the sheet), the cuts by 0."""
    path = shared(tmp_path) / "ring.toml"
    if comm.rank == 0:
        path.write_text(RING)
    comm.barrier()
    result = run_scene(path, path.parent / "run", comm, log=lambda m: None, overrides={"output.vtk": False})
    assert result["status"] == "ok"
    edges = result["draping"]["draw_in"]["per_edge"]
    for name, expected in (("outer", -0.2 * 3.0), ("inner", 0.2 * 1.5), ("start", 0.0), ("end", 0.0)):
        for key in ("min", "max", "mean"):
            assert edges[name][key] == pytest.approx(expected, rel=1e-6, abs=1e-12), (name, key, edges[name])


def test_the_outline_chain_does_not_depend_on_the_facets_order():
    """Two triangles' outlines that touch at one vertex (a pinched boundary), given
    in shuffled facet orders (as ranks gather them): the same loops, point by point."""
    import numpy as np
    from fenics_fibershell.run import draping
    corners = [[(0, 0), (1, 0), (0.5, 1)], [(0, 0), (-1, 0), (-0.5, -1)]]
    facets = [(a, b) for tri in corners for a, b in zip(tri, tri[1:] + tri[:1])]
    xi = np.array([[a, np.add(a, b) / 2, b] for a, b in facets], float)
    X = np.concatenate([xi, np.zeros(xi.shape[:2] + (1,))], axis=2)
    draw_in = np.arange(xi.shape[0] * 3, dtype=float).reshape(-1, 3)
    reference = None
    for seed in range(5):
        order = np.random.default_rng(seed).permutation(len(facets))
        loops = draping._chain(xi[order], X[order], X[order], draw_in[order], [str(k) for k in order])
        points = [np.round(loop["xi"], 12).tolist() for loop in loops]
        reference = reference or points
        assert points == reference and sum(len(p) for p in points) == 3 * len(facets)
