"""The demo runs serially and under mpirun -n 2 with the same numbers, and result
directories are written whole or not at all."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

from fenics_fibershell import postprocess

ROOT = Path(__file__).resolve().parent.parent
MPIRUN = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n", "2"]


def run_demo(out, prefix=()):
    cmd = [*prefix, sys.executable, str(ROOT / "demos" / "expanding_circle.py"), "--out", str(out),
           "--h", "0.3", "--steps", "3"]
    # A fresh mpirun must not inherit this (singleton) MPI process's environment.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    return json.loads((out / "measures.json").read_text())


@pytest.mark.serial
def test_demo_serial_and_mpi_agree_with_closed_forms(tmp_path):
    serial = run_demo(tmp_path / "serial")
    parallel = run_demo(tmp_path / "mpi", MPIRUN)
    assert parallel["ranks"] == 2 and serial["dofs"] == parallel["dofs"]
    for result in (serial, parallel):
        for name, err in result["max_error_vs_closed_form"].items():
            assert err < 1e-10, f"{name}: {err}"
    for a, b in zip(serial["rows"], parallel["rows"]):
        for name in a:
            assert abs(a[name] - b[name]) < 1e-12, name
    for f in ("measures.png", "fields/curvatures.pvd", "fields/displacement.pvd"):
        assert (tmp_path / "mpi" / f).is_file()


@pytest.mark.serial
def test_flagship_demo_under_mpi(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}
    cmd = [*MPIRUN, sys.executable, str(ROOT / "demos" / "inplane_bending_strip.py"), "--out", str(tmp_path / "o"),
           "--betas", "1e-3"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    assert run.returncode == 0, run.stdout + run.stderr
    sweep = json.loads((tmp_path / "o" / "strip.json").read_text())["sweep"]
    assert abs(sweep[0]["tip_uy"] / sweep[0]["beam"] - 1) < 0.01
    assert (tmp_path / "o" / "strip.png").is_file()


def shared(tmp_path):
    """Rank 0's tmp_path on every rank: an output directory is one place for all ranks."""
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


def test_atomic_directory_leaves_nothing_on_failure(tmp_path):
    tmp_path = shared(tmp_path)
    target = tmp_path / "out"
    with pytest.raises(RuntimeError):
        with postprocess.atomic_directory(target) as staging:
            (staging / f"half-{MPI.COMM_WORLD.rank}.json").write_text("{")
            raise RuntimeError("solver failed")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_atomic_directory_replaces_whole(tmp_path):
    tmp_path = shared(tmp_path)
    target = tmp_path / "out"
    for text in ("first", "second"):
        with postprocess.atomic_directory(target) as staging:
            postprocess.write_json(staging / "r.json", {"v": text})
    assert json.loads((target / "r.json").read_text()) == {"v": "second"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
