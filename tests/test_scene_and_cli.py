"""Scene validation (one clear error naming file and key, no output) and the CLI."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

from fenics_fibershell.studies import verify
from fenics_fibershell.cli import main
from fenics_fibershell.run.scene import SceneError, load

comm = MPI.COMM_WORLD
BIAXIAL = (verify.BENCHMARKS / "biaxial.toml").read_text()


def shared_dir(tmp_path):
    return Path(comm.bcast(str(tmp_path), root=0))


def write(tmp_path, text, name="scene.toml"):
    path = shared_dir(tmp_path) / name
    if comm.rank == 0:
        path.write_text(text)
    comm.barrier()
    return path


BAD = [
    ("misspelled key", BIAXIAL.replace("eps_L = 10.0", "eps_l = 10.0"), "energy[1].eps_l", "did you mean 'eps_L'"),
    ("unknown top-level table", BIAXIAL + "\n[solvr]\nsteps = 2\n", "solvr", "did you mean 'solver'"),
    ("missing required key", BIAXIAL.replace("mu = 1.0\n", ""), "energy[0].mu", "is required"),
    ("wrong type", BIAXIAL.replace("steps = 4", 'steps = "four"'), "solver.steps", "must be int"),
    ("negative stiffness", BIAXIAL.replace("eps_a = 2.0", "eps_a = -2.0"), "energy[2].eps_a", "must be >= 0"),
    ("NaN stiffness", BIAXIAL.replace("eps_L = 10.0", "eps_L = nan"), "energy[1].eps_L", "must be finite"),
    ("zero-length fibre", BIAXIAL.replace('direction = ["L", "H"]', "direction = [0.0, 0.0]"),
     "fibres[0].direction", "zero length"),
    ("unknown fibre family", BIAXIAL.replace('fibres = ["warp", "weft"]\neps_L', 'fibres = ["warp", "wft"]\neps_L'),
     "energy[1].fibres[1]", "unknown fibre family 'wft'"),
    ("edge not on the mesh", BIAXIAL.replace('edge = "top"\ntype', 'edge = "upper"\ntype'),
     "boundary[3].edge", "unknown edge 'upper'"),
    ("unknown name in expression", BIAXIAL.replace('"(lam_l - 1) * L * t"', '"(lam_x - 1) * L * t"'),
     "boundary[1].components.x", "unknown name 'lam_x'"),
    ("parameter expression dividing by zero", BIAXIAL.replace('direction = ["L", "H"]', 'direction = ["L", "H / (L - 2)"]'),
     "fibres[0].direction[1]", "cannot be evaluated: float division by zero"),
    ("missing gmsh script", BIAXIAL.replace('mesh = "rectangle"', 'mesh = "gmsh:nosuchmesh"'),
     "geometry.mesh", "no gmsh script"),
    ("not TOML", "title = \n", "", "not valid TOML"),
    ("structural matrix not symmetric",
     BIAXIAL + '\n[[energy]]\nterm = "director_gradient"\nfibres = ["warp"]\nH = [[1.0, 0.2], [0.1, 1.0]]\n',
     "energy[3].H", "must be symmetric"),
    ("structural matrix indefinite",
     BIAXIAL + '\n[[energy]]\nterm = "director_gradient"\nfibres = ["warp"]\nH = [[1.0, 2.0], [2.0, 1.0]]\n',
     "energy[3].H", "positive semi-definite"),
    ("point outside the mesh",
     BIAXIAL + '\n[[output.point]]\nname = "w"\npoint = [5.0, 0.5]\ncomponent = "z"\n',
     "output.point[0].point", "lies outside the rectangle"),
    ("unknown linear solver", BIAXIAL.replace("steps = 4", 'steps = 4\nlinear_solver = "cg"'),
     "solver.linear_solver", "must be one of direct, iterative"),
    ("unknown Newton variant", BIAXIAL.replace("steps = 4", 'steps = 4\nnewton = "quasi"'),
     "solver.newton", "must be one of standard, mip"),
    ("MIP with dynamics", (verify.BENCHMARKS / "cantilever_vibration.toml").read_text().replace(
        "[dynamics]", '[solver]\nnewton = "mip"\n\n[dynamics]'), "solver.newton", "is for static load stepping"),
    ("zero moment axis",
     BIAXIAL + '\n[[output.reaction_moment]]\nname = "M"\nedge = "left"\naxis = [0, 0, 0]\npoint = [0, 0, 0]\n',
     "output.reaction_moment[0].axis", "must not be zero"),
]


@pytest.mark.parametrize("label,text,key,message", BAD, ids=[b[0] for b in BAD])
def test_bad_scene_gives_one_clear_error(tmp_path, label, text, key, message):
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as err:
        load(path)
    assert str(path) in str(err.value) and message in str(err.value)
    assert err.value.key == key


def cli_error(tmp_path, capsys, text):
    """``fibershell run`` on the scene ``text``: exit 2, nothing written; ``(scene path,
    its one line on stderr)``, the line None on ranks other than 0."""
    path = write(tmp_path, text)
    out = shared_dir(tmp_path) / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    assert not out.exists()
    if comm.rank != 0:
        return path, None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return path, err[0]


@pytest.mark.parametrize("label,text,key,message", BAD, ids=[b[0] for b in BAD])
def test_cli_exits_2_with_one_message_and_no_output(tmp_path, capsys, label, text, key, message):
    path, err = cli_error(tmp_path, capsys, text)
    assert err is None or (message in err and str(path) in err), err


# Directions that pass the file check but vanish on the mesh: on the line x = 1
# of the 2 x 1 rectangle, at its single point (1, 0.5), everywhere (UFL
# simplifies "0*x" to a zero, which used to raise "Division by zero" deep
# inside the form build).
@pytest.mark.parametrize("direction,where", [('["x - 1", "0"]', "(x, y) = (1, "),
                                              ('["x - 1", "y - 0.5"]', "(x, y) = (1, 0.5)"),
                                              ('["0*x", "0"]', "(x, y) = (")])
def test_fibre_direction_vanishing_on_the_mesh_is_a_scene_error(tmp_path, capsys, direction, where):
    path = write(tmp_path, BIAXIAL.replace('direction = ["L", "H"]', f"direction = {direction}"))
    out = shared_dir(tmp_path) / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    if comm.rank == 0:
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "fibres[0].direction" in err[0] and "vanishes" in err[0], err
        assert where in err[0] and str(path) in err[0], err
    assert not out.exists()


MSH_SCENE = BIAXIAL.replace('mesh = "rectangle"\ncorners = [[0.0, 0.0], [2.0, 1.0]]\ncells = [4, 2]',
                            'mesh = "msh:sheet.msh"\nedges = ["left", "right", "bottom", "top"]')


@pytest.mark.parametrize("content,message", [(None, "no mesh file"), ("", "is empty")])
def test_mesh_file_missing_or_empty(tmp_path, content, message):
    folder = shared_dir(tmp_path)
    if content is not None and comm.rank == 0:
        (folder / "sheet.msh").write_text(content)
    path = write(tmp_path, MSH_SCENE)
    with pytest.raises(SceneError, match=message) as err:
        load(path)
    assert err.value.key == "geometry.mesh"


def test_mesh_file_unreadable_is_a_scene_error_on_every_rank(tmp_path):
    """A file gmsh cannot read fails on rank 0; every rank raises the same error."""
    from fenics_fibershell.run.simulation import Simulation
    folder = shared_dir(tmp_path)
    if comm.rank == 0:
        (folder / "sheet.msh").write_text("not a mesh\n")
    path = write(tmp_path, MSH_SCENE)
    with pytest.raises(SceneError, match="geometry.mesh: mesh file") as err:
        Simulation(load(path), comm, log=lambda m: None)
    assert err.value.key == "geometry.mesh"


def test_mesh_file_read_and_run(tmp_path):
    """A .msh file written by gmsh (the rectangle with named edges) runs the
    biaxial benchmark to its reference."""
    import gmsh
    folder = shared_dir(tmp_path)
    if comm.rank == 0:
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        occ = gmsh.model.occ
        occ.addRectangle(0, 0, 0, 2, 1)
        occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [1], 1)
        for tag, (name, curve) in enumerate((("bottom", 1), ("right", 2), ("top", 3), ("left", 4)), start=1):
            gmsh.model.addPhysicalGroup(1, [curve], tag)
            gmsh.model.setPhysicalName(1, tag, name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.5)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(folder / "sheet.msh"))
        gmsh.finalize()
    from fenics_fibershell.run.simulation import Simulation
    scene = load(write(tmp_path, MSH_SCENE))
    result = Simulation(scene, comm, log=lambda m: None).run()
    F1 = verify.biaxial_reference(scene, 1.0)["F1"]
    assert result["status"] == "ok" and abs(result["outputs"]["F1"] / F1 - 1) < 1e-8


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        load(shared_dir(tmp_path) / "absent.toml")


def test_empty_gmsh_mesh_and_unmatched_edge_names(tmp_path):
    text = BIAXIAL.replace('mesh = "rectangle"\ncorners = [[0.0, 0.0], [2.0, 1.0]]\ncells = [4, 2]',
                           'mesh = "gmsh:annulus"\noptions = { h = 0.5 }\nedges = ["left", "right", "bottom", "top"]')
    from fenics_fibershell.run.simulation import Simulation
    with pytest.raises(SceneError, match="geometry.edges: the mesh has no edge"):
        Simulation(load(write(tmp_path, text)), comm)


def test_reaction_output_needs_a_prescribed_component(tmp_path):
    text = BIAXIAL.replace('name = "F2"\nedge = "top"\ncomponent = "y"', 'name = "F2"\nedge = "top"\ncomponent = "x"')
    from fenics_fibershell.run.simulation import Simulation
    with pytest.raises(SceneError, match=r"output.reaction\[1\]: component x of edge 'top' is not prescribed"):
        Simulation(load(write(tmp_path, text)), comm)


def test_jit_times_split_into_cold_and_warm(tmp_path):
    """A load whose expression holds a literal never compiled before is a cache
    miss (cold); the second run of the same scene loads everything (warm)."""
    from fenics_fibershell.run.simulation import Simulation
    import time
    literal = comm.bcast(f"{time.time() % 1e4:.6f}", root=0)
    text = BIAXIAL + f'\n[[boundary]]\nedge = "top"\ntype = "traction"\nvalue = [0.0, "1e-12 * t * {literal}", 0.0]\n'
    path = write(tmp_path, text)
    runs = [Simulation(load(path), comm, log=lambda m: None).run()["timings_s"] for _ in range(2)]
    assert "loads" in runs[0]["jit_compiled_forms"] and runs[0]["jit_cold"] > 0.0
    assert runs[1]["jit_compiled_forms"] == [] and runs[1]["jit_cold"] == 0.0
    # compiling the loads form (FFCx + gcc) against finding it in the cache
    assert runs[0]["jit_per_form"]["loads"] > 10 * runs[1]["jit_per_form"]["loads"]


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    path = write(tmp_path, BIAXIAL.replace("eps_a = 2.0", "eps_a = -2.0"))
    out = shared_dir(tmp_path) / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    if comm.rank == 0:
        assert "energy[2].eps_a: must be >= 0" in capsys.readouterr().err
    assert not out.exists()


def test_cli_run_writes_result_fields_and_plot(tmp_path):
    out = shared_dir(tmp_path) / "out"
    assert main(["run", str(verify.BENCHMARKS / "biaxial.toml"), "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "ok" and result["ranks"] == comm.size
    assert result["scene"]["discretisation"]["penalty"] == 32.0          # defaults filled in
    assert set(result["timings_s"]) >= {"mesh", "jit", "assembly", "linear_solve", "total"}
    assert len(result["newton_iterations"]) == 4 and len(result["series"]["F1"]) == 5
    F1 = verify.biaxial_reference(load(verify.BENCHMARKS / "biaxial.toml"), 1.0)["F1"]
    assert abs(result["outputs"]["F1"] - F1) / F1 < 1e-8
    for f in ("load_curves.png", "draping.png", "outline.csv", "fields/displacement.pvd", "fields/fibres.pvd"):
        assert (out / f).is_file(), f
    pieces = "".join(p.read_text() for p in (out / "fields").glob("fibres*.pvtu"))
    for name in ("stretch[warp]", "kappa_g[weft]", "shear_angle_deg[warp,weft]", "membrane_stress_min",
                 "tau^11", "tau^12", "tau^22"):
        assert f'Name="{name}"' in pieces, name
    pieces = "".join(p.read_text() for p in (out / "fields").glob("displacement*.pvtu"))
    for name in ("displacement", "fibre_direction[warp]", "fibre_direction[weft]"):
        assert f'Name="{name}"' in pieces, name


def test_cli_dynamic_run_writes_its_time_series_and_modes(tmp_path):
    """A dynamic scene with [modes]: result.json has the energies' and outputs'
    time series and the modes; energies.png, the motion and the mode shapes
    are written; a relaxation run writes its energies and ends static."""
    out = shared_dir(tmp_path) / "out"
    assert main(["run", str(verify.BENCHMARKS / "cantilever_vibration.toml"), "--out", str(out),
                 "--set", "dynamics.t_end=3.574", "--set", "modes={count=2, about=\"reference\"}"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "ok" and len(result["series"]["t"]) == len(result["energies"]["kinetic"]) == 5
    assert result["energies"]["t"] == result["series"]["t"] and len(result["modes"]["omega"]) == 2
    for f in ("energies.png", "load_curves.png", "fields/motion.pvd", "fields/modes.pvd"):
        assert (out / f).is_file(), f
    frames = (out / "fields" / "motion.pvd").read_text().count("<DataSet")
    assert frames == 2, frames                      # vtk_every = 4: t = 0 and the fourth step
    relaxed = shared_dir(tmp_path) / "relaxed"
    assert main(["run", str(verify.BENCHMARKS / "cantilever_roll.toml"), "--out", str(relaxed),
                 "--set", "solver={relaxation={steps=4}}"]) == 0
    result = json.loads((relaxed / "result.json").read_text())
    assert result["steps"][-1]["static"] and result["energies"]["kinetic"][0] == 0.0
    assert (relaxed / "energies.png").is_file()


def test_cli_solver_failure_exits_1_and_keeps_last_state(tmp_path):
    """Newton limited to one iteration with every stopping tolerance at 0 cannot
    converge (the tangent predictor alone solves this homogeneous state almost
    exactly): the step cuts run out, the run says so, writes the result of the
    last converged state, exits 1."""
    text = BIAXIAL.replace("steps = 4", "steps = 1\nmax_cuts = 2\noptions = { snes_max_it = 1, snes_atol = 0.0, "
                                        "snes_rtol = 0.0, snes_stol = 0.0 }")
    out = shared_dir(tmp_path) / "out"
    assert main(["run", str(write(tmp_path, text)), "--out", str(out)]) == 1
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "failed" and "after 2 step cuts" in result["message"]
    assert result["series"]["t"] == [0.0]
    assert (out / "fields" / "displacement.pvd").is_file()


# multipliers, a thin P3 shell, in-plane bending on the polar map; every case runs on
# 2 ranks against its reference in the suite's MPI stage (test_benchmarks.py)
VERIFY_UNDER_MPI = ["inextensible", "scordelis_lo", "annulus_nominal_polar"]


@pytest.mark.serial
def test_verify_under_mpi_matches_serial(tmp_path):
    """`mpirun -n 2 fibershell verify --case ...` passes and reproduces the serial outputs to 1e-8."""
    from fenics_fibershell.studies.timing import MPIRUN, fresh_mpi_env
    files = {}
    cases = [arg for name in VERIFY_UNDER_MPI for arg in ("--case", name)]
    for label, prefix in (("serial", []), ("mpi", [*MPIRUN, "2"])):
        files[label] = tmp_path / f"{label}.json"
        cmd = [*prefix, sys.executable, "-m", "fenics_fibershell.cli", "verify", "--json", str(files[label]), *cases]
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=fresh_mpi_env())
        assert run.returncode == 0, run.stdout + run.stderr
    serial, mpi = (json.loads(files[k].read_text())["cases"] for k in ("serial", "mpi"))
    assert [c["case"] for c in serial] == [c["case"] for c in mpi] == [c.name for c in verify.CASES
                                                                       if c.name in VERIFY_UNDER_MPI]
    for a, b in zip(serial, mpi):
        for name, values in a["series"].items():
            for x, y in zip(values, b["series"][name]):
                assert abs(x - y) <= 1e-8 * max(1.0, abs(x)), (a["case"], name)


def test_only_the_named_effects_are_built_and_compiled():
    """A membrane scene builds no bending forms and no edge (C0-IP) integrals at
    all; naming in-plane bending adds exactly its own form pair."""
    from fenics_fibershell import compat
    from fenics_fibershell.run.model import Model
    from fenics_fibershell.run.simulation import Simulation
    sim = Simulation(load(verify.BENCHMARKS / "biaxial.toml"), comm, log=lambda m: None)
    sim.run()
    names = list(sim.model.problem.timings.jit_per_form)
    assert names == ["matrix + fibre_stretch[warp] + fibre_stretch[weft] + fibre_angle[warp,weft]"]
    assert not any(compat.has_interior_facet_integrals(f)
                   for f in sim.model.problem.residual_forms + sim.model.problem.jacobian_forms)
    strip = Model(load(verify.BENCHMARKS.parent / "inplane_bending_strip.toml"), comm, log=lambda m: None)
    strip.problem.compile(extra=strip.outputs.jit_forms())
    assert list(strip.problem.timings.jit_per_form) == ["matrix", "fibre_geodesic[warp]", "loads",
                                                         "reaction moment left"]
    with_edges = [compat.has_interior_facet_integrals(f) for f in strip.problem.jacobian_forms]
    assert with_edges == [False, True, False]


GEODESIC = '\n[[energy]]\nterm = "fibre_bending"\nfibres = ["warp", "weft"]\nmode = "geodesic"\nbeta = {}\n'


def test_an_effect_given_with_zero_stiffness_is_never_built(tmp_path):
    """In-plane bending with beta_g = 0 builds the same forms as leaving it out
    (and the same result); with beta_g = 1e-3 its two families are built."""
    from fenics_fibershell.run.simulation import Simulation
    base = (verify.BENCHMARKS / "biaxial.toml").read_text()
    results = {}
    for beta in ("0.0", "1e-3"):
        path = tmp_path / f"{comm.rank}-beta{beta}.toml"
        path.write_text(base + GEODESIC.format(beta))
        results[beta] = Simulation(load(path), comm, log=lambda m: None).run()
    plain = Simulation(load(verify.BENCHMARKS / "biaxial.toml"), comm, log=lambda m: None).run()
    assert results["0.0"]["effects"] == plain["effects"] == [
        "matrix", "fibre_stretch[warp]", "fibre_stretch[weft]", "fibre_angle[warp,weft]"]
    assert results["0.0"]["effects_not_built"] == ["energy[3] (fibre_bending)"]
    assert results["0.0"]["timings_s"]["jit_per_form"].keys() == plain["timings_s"]["jit_per_form"].keys()
    assert results["0.0"]["outputs"]["F1"] == pytest.approx(plain["outputs"]["F1"], rel=1e-12)
    assert results["1e-3"]["effects"] == plain["effects"] + ["fibre_geodesic[warp]", "fibre_geodesic[weft]"]


def test_a_scene_whose_every_term_has_zero_stiffness_is_refused(tmp_path):
    from fenics_fibershell.run.scene import SceneError
    from fenics_fibershell.run.simulation import Simulation
    path = tmp_path / f"{comm.rank}-zero.toml"
    text = (verify.BENCHMARKS / "biaxial.toml").read_text()
    for old in ("mu = 1.0", "eps_L = 10.0", "eps_a = 2.0"):
        assert old in text, old
        text = text.replace(old, old.split("=")[0] + "= 0.0")
    path.write_text(text)
    with pytest.raises(SceneError, match="energy: every energy term has zero stiffness"):
        Simulation(load(path), comm, log=lambda m: None)


def test_iterative_linear_solver_gives_the_direct_result(tmp_path):
    """GMRES + additive Schwarz reproduces the MUMPS run of the Scordelis-Lo roof
    (to 1e-7 of the deflection), here and under mpirun -n 2 (the MPI phase)."""
    from fenics_fibershell.run.simulation import Simulation
    from scenes import variant
    results = {}
    for solver in ("direct", "iterative"):
        results[solver] = Simulation(variant("scordelis_lo.toml", {"solver.linear_solver": solver}), comm,
                                     log=lambda m: None).run()
    direct, iterative = results["direct"], results["iterative"]
    assert iterative["status"] == "ok" and iterative["linear_solver"] == "iterative"
    assert iterative["outputs"]["w_free_edge"] == pytest.approx(direct["outputs"]["w_free_edge"], rel=1e-7)
    assert direct["linear_iterations"] == direct["newton_iterations"] == [1]
    assert iterative["linear_iterations"][0] >= 1


def test_verify_reports_a_case_whose_first_step_fails():
    """No converged step to compare: the row says FAILED instead of raising."""
    case = verify.Case("broken", "biaxial.toml", verify.biaxial_reference, 1e-8, overrides={
        "solver.max_cuts": 0, "solver.options": {"snes_max_it": 1, "snes_atol": 0.0, "snes_rtol": 0.0,
                                                 "snes_stol": 0.0}})
    row = verify.check_case(case, comm)
    assert row["status"] == "failed" and not row["passed"] and row["quantity"] == "-"


def test_overrides_and_set_are_validated_like_the_file(tmp_path):
    """load(path, overrides) and `fibershell run --set` change values before
    validation; a bad override is a scene error naming the key."""
    from fenics_fibershell.run.scene import from_dict, parse_overrides, read, toml_value
    path = verify.BENCHMARKS / "biaxial.toml"
    scene = load(path, {"geometry.cells": [6, 3], "boundary[1].components.x": "0.1 * t",
                        "output.point[0]": {"name": "w", "point": [1.0, 0.5], "component": "z"}})
    assert scene["geometry"]["cells"] == [6, 3] and scene["output"]["point"][0]["name"] == "w"
    assert read(path)["geometry"]["cells"] == [4, 2]                # the file is untouched
    with pytest.raises(SceneError) as err:
        load(path, {"energy[0].mu": -1.0})
    assert err.value.key == "energy[0].mu" and str(path) in str(err.value)
    with pytest.raises(SceneError, match="override: no entry 9"):
        load(path, {"boundary[9].edge": "left"})
    assert from_dict(read(path), path).data == load(path).data
    value = {"edge": "left", "type": "clamped", "value": [0.0, "0.1*t", 1e-3], "flag": True}
    assert parse_overrides([f"boundary[0]={toml_value(value)}", "solver.steps=2", "title=plain"]) == {
        "boundary[0]": value, "solver.steps": 2, "title": "plain"}
    out = shared_dir(tmp_path) / "out"
    assert main(["run", str(path), "--out", str(out), "--set", "solver.steps=2", "--set", "output.vtk=false"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["scene"]["solver"]["steps"] == 2 and len(result["newton_iterations"]) == 2
    assert main(["run", str(path), "--out", str(out), "--set", "solver.stepz=2"]) == 2


# --- gmsh scripts: options checked before gmsh sees them --------------------------
# gmsh 4.8 aborts the process (exit -6, "terminate called after throwing ...") on
# an error inside its mesher, e.g. a sector of negative radius or a mesh size of
# 0: each meshes/*.py checks its options first, and the scene names the option.
ANNULUS = (verify.BENCHMARKS / "annulus.toml").read_text()
ANNULUS_OPTIONS = "options = { inner_radius = 1.5, outer_radius = 3.0, angle = 1.5707963267948966, h = 0.2 }"
STRIP_OPTIONS = "options = { length = 2.0, width = 1.0, n = 4, m = 2, ratio = 1.1 }"
STRIP = BIAXIAL.replace('mesh = "rectangle"\ncorners = [[0.0, 0.0], [2.0, 1.0]]\ncells = [4, 2]',
                        f'mesh = "gmsh:graded_strip"\n{STRIP_OPTIONS}\nedges = ["left", "right", "bottom", "top"]')
assert ANNULUS_OPTIONS in ANNULUS and STRIP_OPTIONS in STRIP


def gmsh_options(text, options, **change):
    """``text`` with the gmsh options table ``options`` changed: ``key=TOML text``,
    or ``key=None`` to delete it; new keys are added."""
    pairs = dict(p.split(" = ") for p in options[len("options = { "):-len(" }")].split(", "))
    for key, value in change.items():
        if value is None:
            pairs.pop(key)
        else:
            pairs[key] = value
    return text.replace(options, "options = { " + ", ".join(f"{k} = {v}" for k, v in pairs.items()) + " }")


GMSH_BAD = [
    ("annulus: negative outer radius", gmsh_options(ANNULUS, ANNULUS_OPTIONS, outer_radius="-3.0"),
     "outer_radius", "must be > 0, got -3.0"),
    ("annulus: negative outer radius, full annulus",
     gmsh_options(ANNULUS, ANNULUS_OPTIONS, outer_radius="-3.0", angle=None), "outer_radius", "must be > 0"),
    ("annulus: inner radius = outer", gmsh_options(ANNULUS, ANNULUS_OPTIONS, inner_radius="3.0"),
     "outer_radius", "must exceed inner_radius = 3.0"),
    ("annulus: inner radius > outer", gmsh_options(ANNULUS, ANNULUS_OPTIONS, inner_radius="4.0"),
     "outer_radius", "must exceed inner_radius = 4.0"),
    ("annulus: zero inner radius", gmsh_options(ANNULUS, ANNULUS_OPTIONS, inner_radius="0.0"),
     "inner_radius", "must be > 0"),
    ("annulus: zero mesh size", gmsh_options(ANNULUS, ANNULUS_OPTIONS, h="0.0"), "h", "must be > 0"),
    ("annulus: negative mesh size", gmsh_options(ANNULUS, ANNULUS_OPTIONS, h="-0.2"), "h", "must be > 0"),
    ("annulus: NaN mesh size", gmsh_options(ANNULUS, ANNULUS_OPTIONS, h="nan"), "h", "must be finite"),
    ("annulus: mesh size giving 1e13 cells", gmsh_options(ANNULUS, ANNULUS_OPTIONS, h="1e-6"), "h", "cells"),
    ("annulus: angle past a full turn", gmsh_options(ANNULUS, ANNULUS_OPTIONS, angle="7.0"), "angle", "must be <="),
    ("annulus: order DOLFINx cannot read", gmsh_options(ANNULUS, ANNULUS_OPTIONS, order="4"), "order", "<= 3"),
    ("annulus: unknown option", gmsh_options(ANNULUS, ANNULUS_OPTIONS, hh="0.2"), "hh",
     "unknown option of meshes/annulus.py (did you mean 'h'?)"),
    ("annulus: a string for a number", gmsh_options(ANNULUS, ANNULUS_OPTIONS, h='"fine"'), "h",
     "must be a number, got 'fine'"),
    ("annulus: a list for a number", gmsh_options(ANNULUS, ANNULUS_OPTIONS, outer_radius="[3.0]"), "outer_radius",
     "must be a number"),
    ("annulus: a boolean for a number", gmsh_options(ANNULUS, ANNULUS_OPTIONS, h="true"), "h", "must be a number"),
    ("strip: negative length", gmsh_options(STRIP, STRIP_OPTIONS, length="-2.0"), "length", "must be > 0"),
    ("strip: zero width", gmsh_options(STRIP, STRIP_OPTIONS, width="0.0"), "width", "must be > 0"),
    ("strip: zero cells along", gmsh_options(STRIP, STRIP_OPTIONS, n="0"), "n", "must be >= 1"),
    ("strip: negative cells across", gmsh_options(STRIP, STRIP_OPTIONS, m="-1"), "m", "must be >= 1"),
    ("strip: a fraction of a cell", gmsh_options(STRIP, STRIP_OPTIONS, n="4.5"), "n", "must be an integer"),
    ("strip: 1e12 cells", gmsh_options(STRIP, STRIP_OPTIONS, n="1000000", m="1000000"), "m", "cells"),
    ("strip: negative ratio", gmsh_options(STRIP, STRIP_OPTIONS, ratio="-1.08"), "ratio", "must be > 0"),
    ("strip: ratio past the floating-point range", gmsh_options(STRIP, STRIP_OPTIONS, n="1000", ratio="10.0"),
     "ratio", "floating-point range"),
    ("strip: unknown option", gmsh_options(STRIP, STRIP_OPTIONS, lenght="2.0"), "lenght",
     "unknown option of meshes/graded_strip.py (did you mean 'length'?)"),
    ("strip: a string for a number", gmsh_options(STRIP, STRIP_OPTIONS, ratio='"1.1"'), "ratio",
     "must be a number, got '1.1'"),
]


@pytest.mark.parametrize("label,text,option,message", GMSH_BAD, ids=[b[0] for b in GMSH_BAD])
def test_bad_gmsh_option_exits_2_naming_the_option(tmp_path, capsys, label, text, option, message):
    path, err = cli_error(tmp_path, capsys, text)
    assert err is None or (f"{path}: geometry.options.{option}: " in err and message in err), err
    with pytest.raises(SceneError) as error:
        load(path)
    assert error.value.key == f"geometry.options.{option}"


def test_each_gmsh_script_checks_its_options_when_called_directly():
    """``from_gmsh_script`` (the API, without a scene) checks them too, on every rank."""
    from fenics_fibershell.discretisation import geometry
    for name, options, option in (("annulus", {"outer_radius": -2.0}, "outer_radius"),
                                  ("annulus", {"h": 0}, "h"), ("annulus", {"radius": 1.0}, "radius"),
                                  ("graded_strip", {"n": 0}, "n"), ("graded_strip", {"ratio": "x"}, "ratio")):
        with pytest.raises(geometry.MeshError) as err:
            geometry.from_gmsh_script(name, comm, **options)
        assert err.value.option == option, (name, options, str(err.value))
    assert sorted(p.stem for p in geometry.MESH_SCRIPTS.glob("*.py")) == \
        ["annulus", "box", "double_dome_tools", "graded_strip", "hemisphere_tools"], \
        "a new gmsh script: add its bad options to GMSH_BAD, or for a tool's surface to tests/test_mesh_tools.py"


def test_good_gmsh_options_still_mesh(tmp_path):
    """The defaults and the demos' options pass the checks and mesh."""
    from fenics_fibershell.discretisation import geometry
    for name, options in (("annulus", {}), ("annulus", {"angle": 1.0, "order": 1}), ("graded_strip", {}),
                          ("graded_strip", {"length": 2, "n": 3, "m": 2, "ratio": 1})):
        mesh, _, _, names = geometry.from_gmsh_script(name, comm, **options)
        assert mesh.topology.index_map(2).size_global > 0 and names, (name, options)
    load(write(tmp_path, ANNULUS))
    load(write(tmp_path, STRIP, "strip.toml"))


CLI = [sys.executable, "-m", "fenics_fibershell.cli"]


@pytest.mark.serial
def test_negative_outer_radius_is_a_one_line_error_not_a_gmsh_abort(tmp_path):
    """The reported case end to end: exit 2 (it was -6, gmsh's abort), one line on
    stderr naming the option, nothing written."""
    path = write(tmp_path, gmsh_options(ANNULUS, ANNULUS_OPTIONS, outer_radius="-3.0"))
    run = subprocess.run([*CLI, "run", str(path), "--out", str(tmp_path / "out")], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 2, (run.returncode, run.stderr[-2000:])
    assert run.stderr.strip().splitlines() == [f"fibershell: error: {path}: geometry.options.outer_radius: "
                                               "must be > 0, got -3.0"], run.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.serial
def test_a_gmsh_mesher_error_is_raised_not_an_abort(tmp_path):
    """An error inside gmsh's mesher that the options' checks do not foresee (a
    mesh size of 0 set by the script itself) is a MeshError with gmsh's message,
    in a process that goes on (gmsh alone aborts it)."""
    program = (
        "from mpi4py import MPI\n"
        "from fenics_fibershell.discretisation import geometry\n"
        "def build(gmsh):\n"
        "    occ = gmsh.model.occ\n"
        "    [(_, s)] = occ.cut([(2, occ.addDisk(0, 0, 0, 2, 2))], [(2, occ.addDisk(0, 0, 0, 1, 1))])[0]\n"
        "    occ.synchronize()\n"
        "    gmsh.model.addPhysicalGroup(2, [s], 1)\n"
        "    gmsh.option.setNumber('Mesh.CharacteristicLengthMax', 0.0)\n"
        "    gmsh.model.mesh.generate(2)\n"
        "try:\n"
        "    geometry._distribute(build, 'the build', MPI.COMM_SELF)\n"
        "except geometry.MeshError as e:\n"
        "    print(e)\n")
    run = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
    assert run.stdout.startswith("the build: gmsh failed: generate: Wrong mesh element size"), run.stdout
