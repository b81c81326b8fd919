"""The discretisation: meshes, the C0 interior penalty, forms, contact and compiling.

- :mod:`.geometry`: reference maps ``X(xi)`` and parameter meshes (rectangles, gmsh).
- :mod:`.c1`: C¹ continuity by a variationally consistent C0 interior penalty.
- :mod:`.problem`: spaces, forms per kernel group of effects, boundary conditions, loads.
- :mod:`.contact`: rigid tools as signed distances, penalty contact and friction.
- :mod:`.surface`: tools from surface meshes: read, checked, sampled as a smooth signed distance.
- :mod:`.jit`: the forms compiled once into the JIT cache, shared out over ranks or cores.
"""
