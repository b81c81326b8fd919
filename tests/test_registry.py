"""Energy terms are declared once (energy.TERMS): the docs table comes from the
declarations, a term declared here runs through scene, forms and solve, and
scene parameters never reach the compiled forms."""
import random
import re
from pathlib import Path

import pytest
from mpi4py import MPI

from fenics_fibershell.theory import energy
from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import SceneError, load
from fenics_fibershell.run.model import Model
from fenics_fibershell.run.simulation import Simulation

comm = MPI.COMM_WORLD
DOCS = Path(__file__).resolve().parent.parent / "docs" / "scenes.md"


def test_docs_table_of_terms_is_the_declarations():
    text = DOCS.read_text()
    table = re.search(r"<!-- terms:begin -->\n(.*?)<!-- terms:end -->", text, re.S).group(1)
    assert table == energy.terms_table()


@pytest.fixture
def area_spring():
    """A toy term declared inside the test: ``k/2 (J - 1)^2`` (force/length)."""
    def build(model, e):
        kin, k = model.kin, model.value(e["k"])
        tau = k * (kin.J - 1) * kin.J * kin.current.a_AB           # 2 dW/da_ab
        return [energy.Effect("area_spring", 0.5 * k * (kin.J - 1) ** 2, tau=tau)]
    energy.declare("area_spring", "`k/2 (J - 1)^2`", {"k": energy.Key("stiffness", units="force/length")},
                   switch=("k",))(build)
    yield
    del energy.TERMS["area_spring"]


def biaxial_with(k):
    """The biaxial sheet, fibres replaced by the toy term, stretched equally (lam) both ways."""
    return load(verify.BENCHMARKS / "biaxial.toml", {
        "energy": [{"term": "matrix", "mu": 1.0}, {"term": "area_spring", "k": k}],
        "parameters.lam_h": 1.1, "parameters.lam_l": 1.1, "output.vtk": False})


def test_a_term_declared_in_a_test_runs(area_spring):
    """Equibiaxial stretch lam: the right-edge force is H [mu (lam - 1/lam) + k (lam^2 - 1) lam]
    (the derivative of the energy with respect to lam_1)."""
    with pytest.raises(SceneError, match=r"energy\[1\]\.k: must be a number or the name of a \[parameters\]"):
        biaxial_with("k_toy")                       # a stiffness named by a parameter that is not there
    scene = load(verify.BENCHMARKS / "biaxial.toml", {
        "energy": [{"term": "matrix", "mu": 1.0}, {"term": "area_spring", "k": "k_toy"}],
        "parameters.k_toy": 3.0, "parameters.lam_h": 1.1, "parameters.lam_l": 1.1})
    result = Simulation(scene, comm, log=lambda m: None).run()
    assert result["status"] == "ok" and "area_spring" in result["effects"]
    p = scene["parameters"]
    for t, F1 in zip(result["series"]["t"][1:], result["series"]["F1"][1:]):
        lam = 1 + (p["lam_l"] - 1) * t
        expected = p["H"] * (1.0 * (lam - 1 / lam) + 3.0 * (lam * lam - 1) * lam)
        assert abs(abs(F1) / expected - 1) < 1e-9, (t, F1, expected)


def test_a_declared_term_is_validated_and_switched_off_from_its_declaration(area_spring):
    with pytest.raises(SceneError, match=r"energy\[1\]\.k: must be >= 0"):
        biaxial_with(-1.0)
    result = Simulation(biaxial_with(0.0), comm, log=lambda m: None).run()
    assert result["effects"] == ["matrix"] and result["effects_not_built"] == ["energy[1] (area_spring)"]


def test_changing_a_parameter_never_recompiles():
    """The flagship strip with a new couple (used inside the expression "M*t")
    and a new in-plane bending stiffness (a stiffness named by a parameter):
    values no run has used before, so a literal in any form would compile."""
    scene = verify.BENCHMARKS.parent / "inplane_bending_strip.toml"
    Simulation(load(scene, {"solver.steps": 1}), comm, log=lambda m: None).run()      # fills the cache
    fresh = comm.bcast(random.Random().uniform(1.0, 2.0), root=0)
    result = Simulation(load(scene, {"solver.steps": 1, "parameters.M": 1e-5 * fresh,
                                     "parameters.beta_g": 1e-3 * fresh}), comm, log=lambda m: None).run()
    assert result["status"] == "ok"
    assert result["timings_s"]["jit_compiled_forms"] == []


def test_families_at_angles_given_by_parameter_expressions_share_one_kernel():
    """The picture frame's fibres at ``a`` and ``"a + 90"`` degrees: an expression of the
    parameters alone enters as one Constant, so both families' stretch forms have the
    same signature (one compile); with ``x`` in it, the expression stays in the form."""
    def stretch_signatures(weft):
        scene = load(verify.BENCHMARKS / "picture_frame.toml", {
            "parameters.a": 30.0, "fibres": [{"name": "warp", "angle": "a"}, {"name": "weft", "angle": weft}]})
        p = Model(scene, comm, log=lambda m: None).problem
        return [p.effect_residual(e).signature() for e in p.effects if e.name.startswith("fibre_stretch")]
    warp, weft = stretch_signatures("a + 90")
    assert warp == weft
    warp, weft = stretch_signatures("a + 90 + 0 * x")
    assert warp != weft


def test_terms_are_dispatched_only_through_their_declarations():
    """No term is spelled out in the scene, the model or the simulation: their
    declarations are the only schema and the only dispatch."""
    package = Path(energy.__file__).parents[1] / "run"
    for module in ("model.py", "simulation.py", "scene.py"):
        source = (package / module).read_text()
        for name in energy.TERMS:
            assert f'== "{name}"' not in source and f'"{name}": ' not in source, (module, name)
