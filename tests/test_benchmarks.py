"""The verify benchmarks as regression tests, the pure-bending convergence order,
and the nominal K_g measure breaking the homogeneous annulus state."""
import math
import re

import pytest
from mpi4py import MPI

from fenics_fibershell import verify
from fenics_fibershell.scene import load
from fenics_fibershell.simulation import Simulation

comm = MPI.COMM_WORLD


@pytest.mark.parametrize("case", verify.CASES, ids=lambda c: c.name)
def test_benchmark(case):
    row = verify.check_case(case, comm)
    assert row["status"] == "ok"
    assert row["rel_error"] <= case.rtol, f"{row['quantity']} at t = {row['t']}: {row['rel_error']:.2e}"


def scene_variant(tmp_path, name, **replacements):
    """Copy a benchmark scene with some lines replaced (regex -> text)."""
    text = (verify.BENCHMARKS / name).read_text()
    for pattern, new in replacements.items():
        text, n = re.subn(pattern, new, text, flags=re.M)
        assert n == 1, pattern
    path = tmp_path / f"{comm.rank}-{name}"
    path.write_text(text)
    return path


def test_pure_bending_converges_at_second_order_with_p2(tmp_path):
    """H error of P2 on two meshes: the measured order must be 2 within 0.4
    (measured 1.8 for 8x4 -> 16x8; the IIPG variant's L2 order for P2 is 2)."""
    errors = []
    for n in (4, 8):
        path = scene_variant(tmp_path, "pure_bending.toml", **{r"^cells = .*$": f"cells = [{2 * n}, {n}]",
                                                               r"^degree = 3$": "degree = 2"})
        scene = load(path)
        result = Simulation(scene, comm).run()
        H = result["series"]["H"][-1]
        exact = verify.pure_bending_reference(scene, 1.0)["H"]
        errors.append(abs(H - exact) / exact)
    order = math.log(errors[0] / errors[1], 2)
    assert 1.6 <= order <= 2.4, f"errors {errors}, order {order:.2f}"


def test_nominal_geodesic_measure_breaks_the_homogeneous_annulus(tmp_path):
    """With K_g = kappa_g lam^2 - kappa_g^0 the fibres 'feel' bending under pure
    dilatation (ERRATA item 5): the cut force leaves the homogeneous value."""
    path = scene_variant(tmp_path, "annulus.toml", **{r'^measure = "stretch_excluded"$': 'measure = "nominal"',
                                                       r"^beta = 0.2$": "beta = 2.0"})
    scene = load(path)
    result = Simulation(scene, comm).run()
    computed = result["series"]["cut_force_y"][-1]
    homogeneous = verify.annulus_reference(scene, 1.0)["cut_force_y"]
    assert result["status"] == "ok"
    assert abs(computed - homogeneous) / abs(homogeneous) > 1e-3
