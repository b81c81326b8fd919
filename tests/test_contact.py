"""Contact with rigid tools (fenics_fibershell.discretisation.contact): the signed distances,
the force balance of a sheet pressed onto a plane, the penetration against the
penalty, and a cantilever strip onto a stop (docs/contact.md derives the references)."""
import math

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fenics_fibershell.discretisation import contact
from fenics_fibershell.run.scene import SceneError, from_dict
from fenics_fibershell.run import fields
from fenics_fibershell.run.model import Model
from fenics_fibershell.run.simulation import Simulation


def test_signed_distances_and_normals():
    """phi and grad phi of each shape at a point, against the geometry by hand."""
    x = np.array([0.3, -0.4, 1.2])
    X, c = ufl.as_vector(x), ufl.as_vector([0.1, 0.2, 0.3])
    a = ufl.as_vector([0.0, 0.0, 1.0])
    r = x - [0.1, 0.2, 0.3]
    rho = math.hypot(r[0], r[1])
    cases = {
        "sphere": (contact.sphere(X, c, 0.5), np.linalg.norm(r) - 0.5, r / np.linalg.norm(r)),
        "cylinder": (contact.cylinder(X, c, a, 0.5), rho - 0.5, np.array([r[0], r[1], 0]) / rho),
        "torus": (contact.torus(X, c, a, 0.4, 0.1), math.hypot(rho - 0.4, r[2]) - 0.1,
                  np.array([(rho - 0.4) * r[0] / rho, (rho - 0.4) * r[1] / rho, r[2]]) / math.hypot(rho - 0.4, r[2])),
        "plane": (contact.plane(X, c, a), r[2], np.array([0.0, 0.0, 1.0])),
    }
    for name, ((phi, grad), phi_ref, grad_ref) in cases.items():
        assert abs(float(phi) - phi_ref) < 1e-14, name
        assert np.allclose([float(grad[i]) for i in range(3)], grad_ref, atol=1e-14), name
    # a die face with an opening of radius 0.5 exists at rho = 0.632 but not inside 0.7
    assert contact.annulus(X, c, a, 0.5) is not None and contact.annulus(X, c, a) is None


def test_force_law_is_c1_and_the_energy_its_integral():
    eps, s = 3.0, 0.2
    d = np.linspace(-0.1, 0.5, 61)
    f = np.array([float(contact.normal_force(ufl.as_ufl(v), eps, s)) for v in d])
    psi = np.array([float(contact.contact_energy(ufl.as_ufl(v), eps, s)) for v in d])
    assert np.all(f[d <= 0] == 0) and np.allclose(f[d >= s], eps * (d[d >= s] - s / 2))
    # psi' = f (central differences of the exact psi), f continuous with a continuous slope at 0 and s
    assert np.allclose(np.gradient(psi, d)[1:-1], f[1:-1], atol=eps * 1e-3)
    slope = np.diff(f) / np.diff(d)
    assert np.max(np.abs(np.diff(slope))) < eps * 0.1


def pressed_sheet(p, penalty, tools=None):
    """A free Koiter square on a plane z = 1e-6 above it (so it starts in contact),
    pushed down by a follower pressure p; in-plane motion held on two edges.
    ``tools`` replaces the plane (``[]``: none)."""
    floor = {"name": "floor", "shape": "plane", "normal": [0, 0, 1], "position": [0, 0, 1e-6], "penalty": penalty}
    return from_dict({
        "title": "sheet pressed onto a plane",
        "geometry": {"mesh": "rectangle", "corners": [[0, 0], [1, 1]], "cells": [4, 4]},
        "energy": [{"term": "koiter", "E": 1000.0, "nu": 0.3, "thickness": 0.01}],
        "boundary": [{"type": "displacement", "edge": "left", "components": {"x": 0.0}},
                     {"type": "displacement", "edge": "bottom", "components": {"y": 0.0}}],
        "loads": {"pressure": -p},
        "tools": [floor] if tools is None else tools,
        "solver": {"stability_check": False}, "output": {"vtk": False},
    }, "pressed.toml")


# the plane as the top face of a meshed box (tools from surface meshes, tests/test_mesh_tools.py)
MESHED_FLOOR = {"name": "floor", "shape": "mesh", "file": "gmsh:box", "axis": [0, 0, 1],
                "options": {"corner": [-1, -1, -1], "opposite": [2, 2, 1e-6], "h": 0.125}}


@pytest.mark.parametrize("kind", ["plane", "mesh"])
def test_pressed_sheet_force_balance_and_penetration_against_the_penalty(kind):
    """The plane carries the whole load (1e-8), its pressure equals the applied one
    at every node, and the uniform penetration is p / eps: it falls as 1/eps.  The
    same for the plane as a meshed box's top face: a flat face is sampled exactly."""
    p, depths = 2.0, []
    for penalty in (1e3, 1e4):
        tools = None if kind == "plane" else [{**MESHED_FLOOR, "penalty": penalty}]
        sim = Simulation(pressed_sheet(p, penalty, tools), MPI.COMM_WORLD, log=lambda m: None)
        result = sim.run()
        assert result["status"] == "ok"
        floor = result["tools"]["floor"]
        assert abs(floor["force"][2] / p - 1) < 1e-8 and abs(floor["force"][0]) < 1e-8 * p
        assert abs(floor["area"] - 1) < 1e-8
        pressure = fields.contact_fields(sim.model)[0].x.array
        assert np.max(np.abs(pressure / p - 1)) < 1e-8
        assert abs(floor["max_penetration"] / (p / penalty) - 1) < 1e-8
        depths.append(floor["max_penetration"])
    assert abs(math.log10(depths[0] / depths[1]) - 1) < 1e-6


def stop_scene(width, boundary=(), stretch=1.0, tool=None):
    """A rigid plane at g = 1e-3 below the tip of a clamped Koiter strip (L = 1, nu = 0,
    EI = 1 per width 0.1) under the tip load P = 2 t P_c, P_c = 3 EI g / L^3 (per width 0.1);
    ``stretch`` parametrises the length by x = stretch xi (a linear reference map);
    ``tool`` replaces the plane."""
    EI, L, b, g, thickness = 1.0, 1.0, 0.1, 1e-3, 0.01
    Pc = 3 * EI * g / L ** 3
    linear = {} if stretch == 1.0 else {"map": "linear", "matrix": [[stretch, 0], [0, 1], [0, 0]]}
    return from_dict({
        "title": "cantilever onto a stop",
        "geometry": {"mesh": "rectangle", "corners": [[0, 0], [L / stretch, width]], "cells": [16, round(2 * width / b)],
                     "diagonal": "crossed", **linear},  # the half is the whole mesh cut along its mid-line
        "discretisation": {"degree": 3},
        "energy": [{"term": "koiter", "E": 12 * EI / (b * thickness ** 3), "nu": 0.0, "thickness": thickness}],
        "boundary": [{"type": "clamped", "edge": "left"},
                     {"type": "traction", "edge": "right", "value": [0, 0, f"-{2 * Pc / b}*t"]}, *boundary],
        "tools": [tool or {"name": "stop", "shape": "plane", "normal": [0, 0, 1], "position": [0, 0, -g]}],
        "solver": {"steps": 4, "stability_check": False}, "output": {"vtk": False}}), Pc, g


def test_cantilever_onto_a_stop():
    """No contact force until P_c, then the stop carries R = P - P_c; the symmetric
    half-width strip carries half of it at the same penetration, and the strip in a
    second parametrisation the same."""
    scene, Pc, g = stop_scene(0.1)
    result = Simulation(scene, log=lambda m: None).run()
    assert result["status"] == "ok"
    series = dict(zip(result["series"]["t"], result["series"]["stop.force"]))
    assert series[0.25] == 0.0 and series[0.5] == 0.0        # the tip reaches the stop at t = 1/2
    assert abs(series[0.75] / (0.5 * Pc) - 1) < 1e-2
    assert abs(series[1.0] / Pc - 1) < 1e-3
    assert result["tools"]["stop"]["max_penetration"] < 1e-2 * g
    half_scene, _, _ = stop_scene(0.05, [{"type": "symmetry", "edge": "top", "component": "y"}])
    half = Simulation(half_scene, log=lambda m: None).run()
    assert abs(half["tools"]["stop"]["force"][2] / (result["tools"]["stop"]["force"][2] / 2) - 1) < 1e-8
    assert abs(half["tools"]["stop"]["max_penetration"] / result["tools"]["stop"]["max_penetration"] - 1) < 1e-8
    # the same strip parametrised by x = 2 xi: the same discrete problem, the same contact force
    stretched = Simulation(stop_scene(0.1, stretch=2.0)[0], log=lambda m: None).run()
    assert abs(stretched["tools"]["stop"]["force"][2] / result["tools"]["stop"]["force"][2] - 1) < 1e-8


def test_no_tools_no_contact_form():
    """A scene without tools builds no contact form (and so compiles none)."""
    sim = Simulation(pressed_sheet(0.0, 1e3, tools=[]), log=lambda m: None)
    assert sim.model.problem.tools == [] and sim.model.outputs.tool_forms == {}
    sim.model.problem.compile()
    assert not [name for name in sim.model.problem.timings.jit_per_form if "contact" in name]
    with_tool = Model(pressed_sheet(1.0, 1e3), log=lambda m: None).problem
    with_tool.compile()
    assert "contact[floor]" in with_tool.timings.jit_per_form


@pytest.mark.parametrize("tool, key, message", [
    ({"name": "a", "shape": "cone"}, "tools[0].shape", "must be one of"),
    ({"name": "a", "shape": "plane"}, "tools[0].normal", "is required"),
    ({"name": "a", "shape": "plane", "normal": [0, 0, 0]}, "tools[0].normal", "must not be zero"),
    ({"name": "a", "shape": "sphere", "radius": -1.0}, "tools[0].radius", "> 0"),
    ({"name": "a", "shape": "torus", "radius": 1.0, "axis": [0, 0, 1]}, "tools[0].minor_radius", "is required"),
    ({"name": "a", "shape": "sphere", "radius": 1.0, "position": [0, 0, "x"]}, "tools[0].position[2]", "unknown name"),
    ({"name": "a", "shape": "sphere", "radius": 1.0, "penalty": "big"}, "tools[0].penalty", "auto"),
    ({"name": "a", "shape": "plane", "normal": [0, 0, 1], "radius": 1.0}, "tools[0].radius", "unknown key"),
    ({"name": "a", "shape": "plane", "normal": [0, 0, 1], "hole_radius": 2.0, "outer_radius": 1.0},
     "tools[0].outer_radius", "must exceed"),
    ({"name": "a", "shape": "sphere", "radius": "R_punch"}, "tools[0].radius", "unknown name 'R_punch'"),
    ({"name": "a", "shape": "sphere", "radius": "1 - 2"}, "tools[0].radius", "> 0"),
    ({"name": "a", "shape": "sphere", "radius": "t"}, "tools[0].radius", "unknown name 't'"),
])
def test_bad_tools_are_named(tool, key, message):
    """Every bad tool key is named; numeric keys may be constant expressions of the
    parameters (resolved when the scene is read), never of ``t``."""
    with pytest.raises(SceneError) as e:
        pressed_sheet(1.0, 1e3, tools=[tool])
    assert e.value.key == key and message in str(e.value) and "pressed.toml" in str(e.value)


def test_run_writes_the_tool_outputs(tmp_path):
    """`run_scene` with a tool: result.json holds its report, fields/contact.pvd its pressure and gap."""
    import json

    from fenics_fibershell.run.scene import toml_value
    from fenics_fibershell.run.simulation import run_scene
    from pathlib import Path
    tmp_path = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))      # one directory for every rank
    scene = tmp_path / "pressed.toml"
    text = "\n".join([
        "[geometry]", 'mesh = "rectangle"', "corners = [[0, 0], [1, 1]]", "cells = [2, 2]",
        "[[energy]]", 'term = "koiter"', "E = 1000.0", "nu = 0.3", "thickness = 0.01",
        "[[boundary]]", 'type = "displacement"', 'edge = "left"', "components = { x = 0.0 }",
        "[[boundary]]", 'type = "displacement"', 'edge = "bottom"', "components = { y = 0.0 }",
        "[loads]", "pressure = -1.0",
        "[[tools]]", 'name = "floor"', 'shape = "plane"', f"normal = {toml_value([0, 0, 1])}",
        f"position = {toml_value([0, 0, 1e-6])}", "penalty = 100.0"])
    if MPI.COMM_WORLD.rank == 0:
        scene.write_text(text)
    MPI.COMM_WORLD.barrier()
    result = run_scene(scene, tmp_path / "out", log=lambda m: None)
    written = json.loads((tmp_path / "out" / "result.json").read_text())
    assert written["tools"]["floor"]["force"][2] == pytest.approx(1.0, rel=1e-8)
    assert written["series"]["floor.force"][-1] == pytest.approx(1.0, rel=1e-8)
    assert result["status"] == "ok" and (tmp_path / "out" / "fields" / "contact.pvd").is_file()
    pvtu = (tmp_path / "out" / "fields" / "contact000000.pvtu").read_text()
    assert "contact_pressure[floor]" in pvtu and "gap[floor]" in pvtu


def test_strip_pulled_over_a_cylinder_carries_the_bending_corrected_tension():
    """Capstan with bending, half a strip (symmetry edge on top of the cylinder): a
    dead tail load T pulls the strip 90 degrees round a frictionless cylinder of radius
    R.  From the elastica's first integral EI kappa^2 / 2 = T (1 - cos theta) on the
    tail and kappa = 1/R at lift-off, the arc carries T cos theta0 = T - EI / (2 R^2):
    0.8 T at EI / (2 R^2 T) = 0.2 (docs/contact.md).  Measured on 192 cells: -1.3e-4
    (P2), -1.1e-6 (P3)."""
    R, b, thickness, EI = 1.0, 0.1, 0.01, 1.0
    T = EI / (2 * R ** 2 * 0.2)
    sim = Simulation(from_dict({
        "title": "strip pulled over a cylinder",
        "geometry": {"mesh": "rectangle", "corners": [[0, 0], [6.0, b]], "cells": [192, 1]},
        "energy": [{"term": "koiter", "E": 12 * EI / thickness ** 3, "nu": 0.0, "thickness": thickness}],
        "boundary": [{"type": "symmetry", "edge": "left", "component": "x"},
                     {"type": "displacement", "edge": "left", "components": {"y": 0.0}},
                     {"type": "traction", "edge": "right", "value": [0, 0, f"-{T}*t"]}],
        # 1e-3 into the strip at the start: contact holds it vertically from the first step
        "tools": [{"name": "drum", "shape": "cylinder", "axis": [0, 1, 0], "radius": R, "position": [0, 0, -R + 1e-3]}],
        "solver": {"steps": 40, "max_cuts": 10, "stability_check": False},
        "output": {"vtk": False, "reaction": [{"name": "Rx", "edge": "left", "component": "x"}]}}),
        log=lambda m: None)
    result = sim.run()
    assert result["status"] == "ok"
    drum = result["tools"]["drum"]
    assert abs(drum["force"][2] / (T * b) - 1) < 1e-8                       # the cylinder carries the tail load
    assert abs(drum["force"][0] + result["outputs"]["Rx"]) < 1e-8 * T * b    # and the symmetry edge its x-part
    assert abs(-result["outputs"]["Rx"] / (T * b) - 0.8) < 5e-4


def sheet_on_a_rough_plane(mu, pull):
    """A stiff Koiter square pressed onto a plane with friction mu by p = 1 and pulled
    along x on its right edge: ``pull`` is that edge's boundary table."""
    return from_dict({
        "title": "sheet pulled over a rough plane",
        "geometry": {"mesh": "rectangle", "corners": [[0, 0], [1, 1]], "cells": [4, 4]},
        "energy": [{"term": "koiter", "E": 1e5, "nu": 0.3, "thickness": 0.01}],
        "boundary": [{"type": "displacement", "edge": "bottom", "components": {"y": 0.0}}, pull],
        "loads": {"pressure": -1.0},
        # 1e-4 = p / eps into the plane: in normal equilibrium from the start, so the first
        # step meets the full tangential stiffness mu p / delta
        "tools": [{"name": "floor", "shape": "plane", "normal": [0, 0, 1], "position": [0, 0, 1e-4],
                   "penalty": 1e4, "friction": mu}],
        "solver": {"steps": 4, "max_cuts": 3, "stability_check": False},
        "output": {"vtk": False, "reaction": [{"name": "Rx", "edge": "right", "component": "x"}]
                   if pull["type"] == "displacement" else []}}, "rough.toml")


def test_friction_needs_mu_N_to_slide():
    """Pulled by its edge through 0.1 in four steps (slip per step 100 delta), the sheet
    drags the friction force mu N = 0.3 (regularisation error (delta / slip)^2 / 2 = 5e-5).
    A dead pull of N mu / 2 holds it (creep of order delta per step); 3 N mu / 2 cannot."""
    mu = 0.3
    sliding = Simulation(sheet_on_a_rough_plane(mu, {"type": "displacement", "edge": "right",
                                                      "components": {"x": "0.1*t"}}), log=lambda m: None).run()
    assert sliding["status"] == "ok"
    # the edge's reaction pulls along +x; the plane's friction on the sheet points along -x
    assert all(abs(R / mu - 1) < 2e-4 for R in sliding["series"]["Rx"][1:])
    assert abs(sliding["tools"]["floor"]["force"][0] / mu + 1) < 2e-4 and sliding["tools"]["floor"]["friction"] == mu

    def pulled(force):
        sim = Simulation(sheet_on_a_rough_plane(mu, {"type": "traction", "edge": "right",
                                                      "value": [f"{force}*t", 0, 0]}), log=lambda m: None)
        from fenics_fibershell import compat
        result = sim.run()
        return result, float(np.max(np.abs(compat.petsc_vector(sim.model.problem.state).array)))
    held, creep = pulled(0.5 * mu)
    delta = held["tools"]["floor"]["slip_regularisation"]
    assert held["status"] == "ok" and creep < 10 * delta
    # 1.5 mu N t exceeds mu N at t = 2/3: the last converged step lies just before it
    # (measured 0.656 with steps of 1/32 near it).  On 2 ranks, 1 run in 53 once flew off
    # to |x| = 3.4e16 where the step test held at |F| = 2.1e7 and said ok
    # (solver.STEP_TEST_NOISE)
    slides, _ = pulled(1.5 * mu)
    assert slides["status"] == "failed" and 0.6 < slides["steps"][-1]["t"] < 2 / 3


def test_a_force_driven_holder_presses_with_its_force():
    """A free sheet between a fixed floor and a holder driven by the force F = 1 + t
    (both start 1e-4 = F(0) / (eps |A|) into it): the holder finds the position where it
    presses with F, and the floor carries F (to 1e-8)."""
    def plane(name, z, normal, **extra):
        return {"name": name, "shape": "plane", "normal": [0, 0, normal], "position": [0, 0, z], "penalty": 1e4,
                **extra}
    sim = Simulation(pressed_sheet(0.0, 1e4, tools=[plane("floor", 1e-4, 1),
                                                     plane("holder", -1e-4, -1, force="1 + t")]),
                     log=lambda m: None)
    result = sim.run()
    assert result["status"] == "ok"
    for name in ("floor", "holder"):
        assert abs(result["tools"][name]["force_along_direction"] / 2 - 1) < 1e-8
        assert abs(result["tools"][name]["max_penetration"] / (2 / 1e4) - 1) < 1e-6
    holder = sim.model.problem.tools[1].drive
    assert abs(float(holder.shift.value) - 2e-4) < 1e-10        # down by the two extra penetrations
