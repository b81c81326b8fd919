"""Tools given as surface meshes (:mod:`surface`, :class:`contact.SampledDistance`):
the sampled distance against the analytic one, the contact results against the
analytic tools', ``side = "inside"``, and bad surfaces named in one line."""
import math

import numpy as np
import pytest
from mpi4py import MPI

from fenics_fibershell.discretisation.surface import DistanceField, Surface
from fenics_fibershell.run.simulation import Simulation

from test_contact import pressed_sheet, stop_scene          # the analytic tools' scenes
from test_scene_and_cli import cli_error, shared_dir

comm = MPI.COMM_WORLD


def sphere(h):
    return Surface.from_gmsh_script("hemisphere_tools", {"part": "punch", "h": h})


def test_sampled_distance_of_a_sphere_converges_at_second_order():
    """The unit sphere triangulated at h and sampled at the median edge: the distance
    within 0.05 of the sphere errs by the facets' chord, O(h^2) (measured 7.8e-3,
    2.3e-3 at h = 0.2, 0.1: 0.19 h^2 and 0.23 h^2), and the normal by O(h) (2.8e-2,
    1.2e-2).  Gradient and Hessian are the field's own derivatives (central
    differences, 1e-6)."""
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(2000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    radii = 1.0 + rng.uniform(-0.05, 0.05, len(directions))
    points = directions * radii[:, None]
    errors = []
    for h in (0.2, 0.1):
        surface = sphere(h)
        surface.check(closed=True)
        spacing = float(np.median(surface.edge_lengths))
        field = DistanceField.sample(surface, spacing, 4 * spacing)
        phi, grad, hessian = field.evaluate(points)
        errors.append((np.abs(phi - (radii - 1.0)).max(), np.linalg.norm(grad - directions, axis=1).max()))
        assert errors[-1][0] < 0.3 * h ** 2 and errors[-1][1] < 0.2 * h, (h, errors[-1])
        step = 1e-6
        for i in range(3):
            shift = np.zeros(3)
            shift[i] = step
            up, down = field.evaluate(points[:20] + shift), field.evaluate(points[:20] - shift)
            assert np.allclose((up[0] - down[0]) / (2 * step), grad[:20, i], atol=1e-6)
            assert np.allclose((up[1] - down[1]) / (2 * step), hessian[:20, :, i], atol=1e-5)
    order = math.log2(errors[0][0] / errors[1][0])
    assert 1.5 < order < 2.5, errors
    # far inside and far outside: the clamped band, signed
    phi, _, _ = field.evaluate(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.8]]))
    assert phi[0] == pytest.approx(-field.band) and phi[1] == pytest.approx(field.band)


def test_a_flat_face_is_reproduced_exactly():
    """The quasi-interpolant reproduces cubics: near a box's top face, farther than 3
    spacings (its reach) from the edges and from the mid-plane where the distance
    inside folds, the field is the height to round-off."""
    surface = Surface.from_gmsh_script("box", {"corner": [-1, -1, -1], "opposite": [2, 2, 0], "h": 0.1})
    field = DistanceField.sample(surface, 0.1, 0.4)
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(0, 1, 200), rng.uniform(0, 1, 200), rng.uniform(-0.15, 0.1, 200)])
    phi, grad, hessian = field.evaluate(points)
    assert np.abs(phi - points[:, 2]).max() < 1e-12
    assert np.abs(grad - [0, 0, 1]).max() < 1e-12 and np.abs(hessian).max() < 1e-10


def test_ranks_sharing_the_sampling_get_the_whole_field():
    """DistanceField.sample with the world communicator (each rank queries every
    size-th grid point) gives every rank the field one rank alone samples, exactly."""
    surface = sphere(0.2)
    spacing = float(np.median(surface.edge_lengths))
    shared = DistanceField.sample(surface, spacing, 4 * spacing, comm)
    alone = DistanceField.sample(surface, spacing, 4 * spacing, MPI.COMM_SELF)
    assert np.array_equal(shared.coefficients, alone.coefficients) and np.array_equal(shared.origin, alone.origin)


@pytest.mark.parametrize("kind", ["plane", "mesh"])
def test_a_sheet_inside_its_tool(kind):
    """``side = "inside"``: the sheet held inside the tool, pressed onto its floor.  The
    analytic plane with its normal down, and the inside of a closed box, each with its
    floor at z = 1e-6 (so that the sheet starts in contact), carry p x area to 1e-8."""
    p, penalty = 2.0, 1e3
    tool = {"name": "cup", "side": "inside", "penalty": penalty, "axis": [0, 0, 1]}
    if kind == "plane":
        tool.update(shape="plane", normal=[0, 0, -1], position=[0, 0, 1e-6])
        del tool["axis"]
    else:
        tool.update(shape="mesh", file="gmsh:box", options={"corner": [-1, -1, 1e-6], "opposite": [2, 2, 1], "h": 0.125})
    result = Simulation(pressed_sheet(p, penalty, [tool]), comm, log=lambda m: None).run()
    assert result["status"] == "ok"
    cup = result["tools"]["cup"]
    if kind == "mesh":
        assert cup["surface"]["closed"] and cup["surface"]["grid_spacing"] == pytest.approx(0.125)
        assert result["timings_s"]["tool_distance"] > 0
    assert abs(cup["force"][2] / p - 1) < 1e-8 and abs(cup["max_penetration"] / (p / penalty) - 1) < 1e-8


def test_cantilever_onto_a_meshed_stop():
    """The stop of tests/test_contact.py as the top face of a meshed box: no force until
    P_c, then R = P - P_c (1e-3), and the force equals the analytic stop's to the solver
    tolerance (1e-6; measured 5.3e-8 on 2 ranks)."""
    analytic, Pc, g = stop_scene(0.1)
    meshed, _, _ = stop_scene(0.1, tool={"name": "stop", "shape": "mesh", "file": "gmsh:box", "axis": [0, 0, 1],
                                         "options": {"corner": [-1, -1, -1], "opposite": [2, 1.1, -g], "h": 0.1}})
    results = [Simulation(scene, log=lambda m: None).run() for scene in (analytic, meshed)]
    series = dict(zip(results[1]["series"]["t"], results[1]["series"]["stop.force"]))
    assert series[0.25] == 0.0 and series[0.5] == 0.0
    assert abs(series[1.0] / Pc - 1) < 1e-3
    assert abs(results[1]["tools"]["stop"]["force"][2] / results[0]["tools"]["stop"]["force"][2] - 1) < 1e-6


def _stl(path, points, triangles):
    """An STL file of ``triangles`` (written on rank 0)."""
    import meshio
    if comm.rank == 0:
        with np.errstate(invalid="ignore"):          # meshio's normal of a degenerate triangle
            meshio.write_points_cells(str(path), np.asarray(points, float), [("triangle", np.asarray(triangles))])
    comm.barrier()


SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
TETRAHEDRON = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
OUTWARD = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]


def test_the_tetrahedron_passes_the_checks():
    """The reference for the bad surfaces below: a closed, outward-oriented tetrahedron."""
    surface = Surface(np.array(TETRAHEDRON, float), np.array(OUTWARD))
    surface.check(closed=True)
    assert surface.volume == pytest.approx(1 / 6)


SCENE = """title = "sheet on a mesh tool"
[geometry]
mesh = "rectangle"
corners = [[0.0, 0.0], [1.0, 1.0]]
cells = [2, 2]
[[energy]]
term = "koiter"
E = 1000.0
nu = 0.3
thickness = 0.01
[loads]
pressure = -1.0
[[tools]]
name = "mould"
shape = "mesh"
"""
BAD_SURFACES = [
    ("missing file", 'file = "nowhere.stl"', None, "tools[0].file", "no surface file"),
    ("unknown format", 'file = "mould.step"', None, "tools[0].file", "must be a .stl, .obj, .msh file"),
    ("unreadable file", 'file = "mould.stl"', "garbage", "tools[0].file", "cannot be read"),
    ("open surface inside", 'file = "mould.stl"\nside = "inside"', (SQUARE, [[0, 1, 2], [0, 2, 3]]),
     "tools[0].file", "not closed"),
    ("degenerate triangle", 'file = "mould.stl"', (TETRAHEDRON + [[2, 0, 0]], OUTWARD + [[0, 1, 4]]),
     "tools[0].file", "degenerate"),
    ("inconsistent normals", 'file = "mould.stl"', (TETRAHEDRON, [[0, 2, 1], [0, 3, 1], [1, 2, 3], [0, 3, 2]]),
     "tools[0].file", "not consistently oriented"),
    ("inward normals inside", 'file = "mould.stl"\nside = "inside"', (TETRAHEDRON, [t[::-1] for t in OUTWARD]),
     "tools[0].file", "point into the body"),
    ("bad script option", 'file = "gmsh:box"\noptions = { h = -1.0 }', None, "tools[0].options.h", "must be > 0"),
    ("double dome: domes apart", 'file = "gmsh:double_dome_tools"\noptions = { c = 1.2 }', None,
     "tools[0].options.c", "must be < R_p = 1.0 (the domes must overlap)"),
    ("double dome: waist too tight for the holder's rim",
     'file = "gmsh:double_dome_tools"\noptions = { part = "holder", r_w = 0.4 }', None, "tools[0].options.r_w",
     "must be > 0.5"),
    ("double dome: plate inside the opening", 'file = "gmsh:double_dome_tools"\noptions = { extent = 2.0 }', None,
     "tools[0].options.extent", "must be > 2.35"),
    ("double dome: unknown part", 'file = "gmsh:double_dome_tools"\noptions = { part = "lid" }', None,
     "tools[0].options.part", "must be one of punch, die, holder"),
    ("unknown script", 'file = "gmsh:no_such_tool"', None, "tools[0].file", "no gmsh script"),
    ("bad spacing", 'file = "gmsh:box"\nspacing = "fine"', None, "tools[0].spacing", "must be a length"),
]


@pytest.mark.parametrize("label,keys,content,key,message", BAD_SURFACES, ids=[b[0] for b in BAD_SURFACES])
def test_a_bad_surface_exits_2_naming_the_key(tmp_path, capsys, label, keys, content, key, message):
    directory = shared_dir(tmp_path)
    if isinstance(content, str):
        if comm.rank == 0:
            (directory / "mould.stl").write_text(content)
        comm.barrier()
    elif content is not None:
        _stl(directory / "mould.stl", *content)
    path, err = cli_error(tmp_path, capsys, SCENE + keys + "\n")
    assert err is None or (f"{path}: {key}: " in err and message in err), err



@pytest.mark.parametrize("kind", ["plane", "mesh"])
def test_a_sheet_pushed_deep_into_a_tool_is_reported(kind):
    """A penalty far too soft for the load (p / eps = 0.4, more than a cell of the
    4 x 4 sheet, and for the meshed box more than 3/4 of its band, 0.5): the run
    converges, and result.json warns that the sheet may have passed through."""
    p, penalty = 2.0, 5.0
    tools = None if kind == "plane" else [{"name": "floor", "shape": "mesh", "file": "gmsh:box", "penalty": penalty,
                                           "options": {"corner": [-1, -1, -3], "opposite": [2, 2, 1e-6], "h": 0.125}}]
    result = Simulation(pressed_sheet(p, penalty, tools), comm, log=lambda m: None).run()
    assert result["status"] == "ok"
    assert result["tools"]["floor"]["max_penetration"] > 0.35
    assert any("tool floor: the sheet penetrated it by" in w and "passed through" in w for w in result["warnings"])


def test_moving_or_resampling_a_mesh_tool_recompiles_nothing():
    """The distance is data: a second scene with the box elsewhere, triangulated and
    sampled more finely, compiles no form the first did not (result.json's JIT fields)."""
    box = {"name": "floor", "shape": "mesh", "file": "gmsh:box", "penalty": 1e3,
           "options": {"corner": [-1, -1, -1], "opposite": [2, 2, 1e-6], "h": 0.25}}
    first = Simulation(pressed_sheet(2.0, 1e3, [box]), comm, log=lambda m: None).run()
    moved = {**box, "position": [0.1, -0.2, 0.0], "spacing": 0.1,
             "options": {"corner": [-2, -1, -1], "opposite": [2, 3, 0.0], "h": 0.1}}
    second = Simulation(pressed_sheet(2.0, 1e3, [moved]), comm, log=lambda m: None).run()
    assert first["status"] == second["status"] == "ok"
    assert second["timings_s"]["jit_compiled_forms"] == []
    assert second["tools"]["floor"]["surface"]["grid_spacing"] == pytest.approx(0.1)


def test_a_force_driven_meshed_holder_presses_with_its_force():
    """tests/test_contact.py's force-driven holder as the bottom face of a meshed box:
    it finds the position where it presses with F = 1 + t, and the floor carries F
    (to 1e-8)."""
    floor = {"name": "floor", "shape": "plane", "normal": [0, 0, 1], "position": [0, 0, 1e-4], "penalty": 1e4}
    holder = {"name": "holder", "shape": "mesh", "file": "gmsh:box", "axis": [0, 0, -1], "penalty": 1e4,
              "position": [0, 0, -1e-4], "force": "1 + t",
              "options": {"corner": [-1, -1, 0], "opposite": [2, 2, 1], "h": 0.125}}
    result = Simulation(pressed_sheet(0.0, 1e4, tools=[floor, holder]), comm, log=lambda m: None).run()
    assert result["status"] == "ok"
    for name in ("floor", "holder"):
        assert abs(result["tools"][name]["force_along_direction"] / 2 - 1) < 1e-8
        assert abs(result["tools"][name]["max_penetration"] / (2 / 1e4) - 1) < 1e-6


@pytest.mark.parametrize("suffix", [".obj", ".msh"])
def test_obj_and_msh_files_are_read(tmp_path, suffix):
    """meshio writes the tetrahedron as OBJ and as gmsh .msh; read back, it passes the
    checks with its volume 1/6."""
    import meshio
    path = shared_dir(tmp_path) / f"tetrahedron{suffix}"
    if comm.rank == 0:
        meshio.write_points_cells(str(path), np.array(TETRAHEDRON, float), [("triangle", np.array(OUTWARD))])
    comm.barrier()
    surface = Surface.read(path)
    surface.check(closed=True)
    assert len(surface.triangles) == 4 and surface.volume == pytest.approx(1 / 6)


@pytest.mark.parametrize("part, points, expected", [
    # the dome's tip; the saddle's lowest point: the fillet's rolling ball touches both
    # spheres, its centre at R_p + r_s from theirs, so the saddle lies at sqrt((R_p + r_s)^2 - c^2) - r_s
    ("punch", [[0.75, 0.0, -1.0], [0.0, 0.0, -(math.sqrt(1.4 ** 2 - 0.75 ** 2) - 0.4)]], [0.0, 0.0]),
    # the opening's waist in plan, r_w about a centre at R_d + r_w from the discs' centres;
    # the flat top where the fillet r_f ends, R_d + r_f from a disc's centre; 0.1 above
    # the fillet along its 45-degree normal from its centre (R_d + r_f, -r_f)
    ("die", [[0.0, math.sqrt(1.9 ** 2 - 0.75 ** 2) - 0.8, -0.45], [0.75, 1.4, 0.0],
             [0.75, 1.4 - 0.4 / math.sqrt(2), -0.3 + 0.4 / math.sqrt(2)]], [0.0, 0.0, 0.1]),
    # the holder's opening is the die's grown by r_f: its waist radius is r_w - r_f
    ("holder", [[0.0, math.sqrt(1.9 ** 2 - 0.75 ** 2) - 0.5, 0.45], [0.75, 1.7, -0.1]], [0.0, 0.1]),
])
def test_double_dome_tools_have_their_designed_shapes(part, points, expected):
    """meshes/double_dome_tools.py (its defaults: R_p 1, c 0.75, r_s 0.4, R_d 1.1, r_w 0.8,
    r_f 0.3, r_h 0.2) builds closed, outward surfaces whose distances at points placed by
    the construction are the designed ones, to the facets' chord (h^2 / (8 r) = 2e-3 for
    r_f at h = 0.05; measured below 1.1e-3)."""
    surface = Surface.from_gmsh_script("double_dome_tools", {"part": part, "h": 0.05})
    surface.check(closed=True)
    assert surface.is_closed and surface.volume > 0
    distance = surface.signed_distance(np.array(points), 1.0)
    assert np.allclose(distance, expected, atol=2e-3), distance
