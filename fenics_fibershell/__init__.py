"""fenics_fibershell: Kirchhoff–Love shells with embedded fibre families that
resist stretching, shearing, out-of-plane bending, geodesic torsion and
in-plane (geodesic) bending, in FEniCSx (DOLFINx 0.5.2).

- :mod:`.theory`: kinematics and stored-energy terms, in UFL in the paper's notation.
- :mod:`.discretisation`: meshes, the C0 interior penalty, forms, contact, compiling.
- :mod:`.solvers`: Newton along a load path or in time, eigenproblems, stability.
- :mod:`.run`: a scene file turned into a model, run, and written.
- :mod:`.studies`: verification, and what accuracy and speed cost.
- :mod:`.compat`: every call that depends on the DOLFINx version.
- :mod:`.cli`: the ``fibershell`` command.
"""

__version__ = "0.1.0"
