"""fenics_fibershell: Kirchhoff–Love shells with embedded fibre families that
resist stretching, shearing, out-of-plane bending, geodesic torsion and
in-plane (geodesic) bending, in FEniCSx (DOLFINx 0.5.2)."""

__version__ = "0.1.0"
