"""The pin-jointed net on a sphere (fenics_fibershell.studies.fishnet), the draping
demo's independent check: its construction, and the shear against Hazzidakis'
formula (the shear at a node = the solid angle of the net between it and the pole)."""
import numpy as np
import pytest

from fenics_fibershell.studies import fishnet


@pytest.fixture(scope="module")
def net():
    return fishnet.drape_sphere(1.0, 0.01, 92.0)


def test_every_link_has_length_d_and_every_node_is_on_the_sphere(net):
    for axis in (0, 1):
        links = np.linalg.norm(np.diff(net.x, axis=axis), axis=2)
        assert np.nanmax(np.abs(links / net.d - 1)) < 1e-8
    off_sphere = np.abs(np.linalg.norm(net.x, axis=2) - 1)
    # to round-off on the hemisphere and well past it (measured 4.4e-16 up to 120
    # degrees from the pole) ...
    assert np.nanmax(np.where(net.polar_angle() <= 120.0, off_sphere, np.nan)) < 1e-14
    # ... and where the net's corners fold on towards the far pole the closing
    # formula's square root cancels digits (measured 1.3e-12 at 134 degrees on an
    # AMD EPYC, below 1e-12 on an Intel Xeon); a wrong formula is off by O(d^2)
    assert np.nanmax(off_sphere) < 1e-10
    assert np.isfinite(net.x).all()         # the hemisphere closes: the net covers it whole


def test_shear_is_the_enclosed_solid_angle():
    """Hazzidakis: gamma(node) = the integral of K over the net quadrilateral from the
    pole; the discrete net departs from it at O(d^2) (measured 2.0e-4, 5.1e-5 degrees
    at 60 degrees from the pole, d = 0.01, 0.005)."""
    gaps = []
    for d in (0.01, 0.005):
        net = fishnet.drape_sphere(1.0, d, 62.0)
        n, polar = net.n, net.polar_angle()
        k = int(np.argmin([abs(polar[n + k, n + k] - 60.0) for k in range(n + 1)]))
        gamma = net.shear_angle()[n + k, n + k]
        assert 26.0 < gamma < 28.0
        gaps.append(abs(gamma - fishnet.enclosed_solid_angle(net, k, k)))
    assert gaps[0] < 1e-3 and 3.0 < gaps[0] / gaps[1] < 5.0


def test_shear_is_symmetric_and_independent_of_the_radius(net):
    gamma = net.shear_angle()
    assert np.allclose(gamma, gamma.T, atol=1e-9)              # warp <-> weft
    assert np.allclose(gamma, -gamma[::-1, :], atol=1e-9)      # a mirrored quadrant shears the other way
    small = fishnet.drape_sphere(0.2, 0.002, 92.0)
    assert np.allclose(small.shear_angle(), gamma, atol=1e-6)
    rotated = fishnet.drape_sphere(1.0, 0.01, 92.0, warp_angle=45.0)
    assert np.allclose(rotated.shear_angle(), gamma, atol=1e-9)  # a sphere has no preferred direction


def test_diagonal_shear_at_the_equator(net):
    """52.4 degrees at the equator on the diagonal (docs/notes/draping-research.md,
    Richardson-extrapolated from d = 0.01, 0.005, 0.0025)."""
    n, polar, gamma = net.n, net.polar_angle(), net.shear_angle()
    diagonal = [(polar[n + k, n + k], gamma[n + k, n + k]) for k in range(n + 1)]
    assert abs(np.interp(90.0, *zip(*diagonal)) - 52.4) < 0.05
