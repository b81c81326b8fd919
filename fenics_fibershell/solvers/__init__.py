"""The solvers: Newton along a load path or in time, eigenproblems, stability.

- :mod:`.solver`: assembly at a state, linear solvers, Newton (SNES) and load stepping.
- :mod:`.mip`: Newton with the strains held at the quadrature points (MIP).
- :mod:`.dynamics`: generalized-alpha and energy-conserving time stepping, relaxation.
- :mod:`.modes`: the mass matrix, vibration modes and linearised buckling (SLEPc).
- :mod:`.stability`: the inertia of the tangent at a converged state; the inf-sup constant.
"""
