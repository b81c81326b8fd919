"""Kinematic drape of a woven fabric on a sphere: the pin-jointed net (fishnet).

The independent check of the draping demo (docs/contact.md).  The fabric is a net
of inextensible fibres, pin-jointed at the crossings and free to shear (Mack &
Taylor 1956; Van Der Weeen 1991, *IJNME*): every link has the same length ``d``.
Two generator fibres start at the pole along geodesics (great circles) in the
warp and weft directions; every other node ``C`` follows from its two known
neighbours ``A`` (along the warp) and ``B`` (along the weft) as the point of the
sphere at distance ``d`` from both, on the side away from the cell's fourth
node.  On a sphere of radius ``R`` about the origin this is closed form:
``C.A = C.B = R^2 - d^2/2`` and ``|C| = R`` give ``C = alpha (A + B) + gamma A x B``.

The shear angle at a node is 90 degrees less the angle between the warp and the
weft there (central differences of the node positions; one-sided at the net's
edge).  In the continuum limit the net is a Chebyshev net, and on the sphere the
shear at a node equals the solid angle of the net quadrilateral spanned by the
pole and the node (Hazzidakis' formula; :func:`enclosed_solid_angle`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Net:
    """Nodes ``x[i + n, j + n]`` (shape ``(2n+1, 2n+1, 3)``, NaN where the net
    cannot close) for warp index ``i`` and weft index ``j`` in ``-n..n``, link
    length ``d`` (length) on a sphere of ``radius`` about the origin, pole ``+z``."""
    x: np.ndarray
    d: float
    radius: float

    @property
    def n(self) -> int:
        return (self.x.shape[0] - 1) // 2

    def shear_angle(self) -> np.ndarray:
        """Shear angle (degrees, 90 less the warp-weft angle) at every node."""
        warp = np.gradient(self.x, axis=0)
        weft = np.gradient(self.x, axis=1)
        cos = np.sum(warp * weft, axis=2) / (np.linalg.norm(warp, axis=2) * np.linalg.norm(weft, axis=2))
        return 90.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))

    def polar_angle(self) -> np.ndarray:
        """Angle (degrees) of each node from the pole, seen from the centre."""
        return np.degrees(np.arccos(np.clip(self.x[..., 2] / self.radius, -1.0, 1.0)))


def _close_cell(A, B, D, d, R):
    """The node at distance ``d`` from ``A`` and ``B`` on the sphere, away from ``D``
    (rows of points; NaN where no such node exists)."""
    m = np.sum(A * B, axis=-1, keepdims=True)
    k = R ** 2 - d ** 2 / 2
    alpha = k / (R ** 2 + m)
    normal = np.cross(A, B)
    with np.errstate(invalid="ignore"):
        gamma = np.sqrt((R ** 2 - alpha ** 2 * (2 * R ** 2 + 2 * m)) / np.sum(normal * normal, axis=-1, keepdims=True))
    candidates = [alpha * (A + B) + s * gamma * normal for s in (1.0, -1.0)]
    far = np.sum((candidates[0] - D) ** 2, axis=-1) >= np.sum((candidates[1] - D) ** 2, axis=-1)
    return np.where(far[:, None], candidates[0], candidates[1])


def drape_sphere(radius: float, d: float, polar_extent: float, warp_angle: float = 0.0) -> Net:
    """The pin-jointed net with link ``d`` on a sphere of ``radius`` (length), with
    geodesic generators from the pole along ``warp_angle`` and ``warp_angle + 90``
    (degrees from ``+x``) reaching ``polar_extent`` (degrees from the pole)."""
    R = float(radius)
    step = 2 * np.arcsin(d / (2 * R))                   # the arc whose chord is d
    n = int(np.floor(np.radians(polar_extent) / step))
    x = np.full((2 * n + 1, 2 * n + 1, 3), np.nan)
    s = np.arange(-n, n + 1) * step
    for axis, angle in ((0, warp_angle), (1, warp_angle + 90.0)):
        e = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle)), 0.0])
        line = R * (np.sin(s)[:, None] * e + np.cos(s)[:, None] * np.array([0.0, 0.0, 1.0]))
        if axis == 0:
            x[:, n] = line
        else:
            x[n, :] = line
    # each quadrant grows from its generators, one anti-diagonal i + j = k at a time
    for si in (1, -1):
        for sj in (1, -1):
            for k in range(2, 2 * n + 1):
                i = np.arange(max(1, k - n), min(n, k - 1) + 1)
                j = k - i
                I, J = n + si * i, n + sj * j
                x[I, J] = _close_cell(x[I - si, J], x[I, J - sj], x[I - si, J - sj], d, R)
    return Net(x, d, R)


def _triangle_solid_angle(a, b, c):
    """Solid angle of the geodesic triangle of unit vectors ``a, b, c``
    (Van Oosterom & Strackee 1983)."""
    numerator = np.abs(np.sum(a * np.cross(b, c), axis=-1))
    denominator = 1 + np.sum(a * b, axis=-1) + np.sum(b * c, axis=-1) + np.sum(c * a, axis=-1)
    return 2 * np.arctan2(numerator, denominator)


def enclosed_solid_angle(net: Net, i: int, j: int) -> float:
    """Solid angle (degrees) of the net cells between the pole and node ``(i, j)``
    of the first quadrant (``i, j > 0``): each cell a pair of geodesic triangles.
    Hazzidakis' formula makes it the shear at the node in the limit ``d -> 0``."""
    n = net.n
    u = net.x[n:n + i + 1, n:n + j + 1] / net.radius
    a, b, c, e = u[:-1, :-1], u[1:, :-1], u[1:, 1:], u[:-1, 1:]
    return float(np.degrees(np.sum(_triangle_solid_angle(a, b, c) + _triangle_solid_angle(a, c, e))))
