"""``fibershell bench scale`` on two small meshes: the files it writes, and that
every series (serial, 2 ranks, MUMPS, GMRES + ASM) solves the same problem to
solver tolerance (tests, not timings)."""
import json

import pytest

from fenics_fibershell.studies import scaling

pytestmark = [pytest.mark.serial, pytest.mark.xdist_group("bench_scale")]      # one study, one worker


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("scale") / "scale"
    return out, scaling.scale(out, quick=True, log=lambda m: None)


def test_the_study_writes_its_json_plot_and_table(study):
    out, doc = study
    for name in ("scale.json", "scale.png", "summary.md"):
        assert (out / name).stat().st_size > 0, name
    stored = json.loads((out / "scale.json").read_text())
    runs = stored["runs"]
    assert len(runs) == len(scaling.CELLS["quick"]) * len(scaling.SERIES)
    assert {r["status"] for r in runs} == {"ok"}
    # P3 on n x n cells: 3 (3n + 1)^2 unknowns
    assert sorted({r["dofs"] for r in runs}) == [3 * (3 * n + 1) ** 2 for n in scaling.CELLS["quick"]]
    assert {r["ranks"] for r in runs} == {1, 2}
    for r in runs:
        assert r["peak_memory_mib"] >= r["peak_memory_max_rank_mib"] > 0
        if r["linear_solver"] == "direct":
            assert r["krylov_iterations"] == [1, 1]
        else:
            assert min(r["krylov_iterations"]) >= 1
    assert [s["dofs"] for s in stored["speedup"]] == sorted({r["dofs"] for r in runs})
    assert "| 16 x 16 | 7203 |" in (out / "summary.md").read_text()


def test_every_series_gives_the_same_deflection(study):
    """Serial, 2 ranks, direct and iterative: the free-edge deflection to 1e-7
    (the GMRES tolerance is 1e-8), and within 1e-4 of the converged 0.30059246
    on 16 x 16 (docs/accuracy.md): the first Newton iteration is the linear solve."""
    _, doc = study
    assert doc["agreement"] < 1e-7
    fine = [r for r in doc["runs"] if r["cells"] == 16]
    assert all(abs(-r["w_free_edge"] / 0.30059246 - 1) < 1e-4 for r in fine)


def test_bench_scale_refuses_mpirun_of_its_own(monkeypatch, capsys):
    from fenics_fibershell import cli

    class TwoRanks:
        size, rank = 2, 0
    monkeypatch.setattr(cli.MPI, "COMM_WORLD", TwoRanks)
    assert cli.main(["bench", "scale", "--quick"]) == 2
    assert "start it without mpirun" in capsys.readouterr().err
