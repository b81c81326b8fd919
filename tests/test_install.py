"""The set-up path: install script, Makefile, CI entry, Dockerfile and README agree."""
import os
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.serial


def run_install(env_extra):
    env = dict(os.environ, **env_extra)
    return subprocess.run(["bash", str(ROOT / "scripts" / "install.sh")], env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("release", ['ID=ubuntu\nVERSION_ID="22.04"\nPRETTY_NAME="Ubuntu 22.04"',
                                     'ID=debian\nVERSION_ID="11"\nPRETTY_NAME="Debian GNU/Linux 11"'])
def test_install_refuses_other_releases(tmp_path, release):
    fake = tmp_path / "os-release"
    fake.write_text(release + "\n")
    result = run_install({"FIBERSHELL_OS_RELEASE": str(fake)})
    assert result.returncode == 1
    assert "Debian 12 (bookworm)" in result.stderr
    assert "installing" not in result.stdout


def test_install_second_run_installs_nothing():
    result = run_install({})
    assert result.returncode == 0, result.stderr
    assert "installing" not in result.stdout and "creating venv" not in result.stdout
    assert "ready (DOLFINx 0.5.2" in result.stdout


def test_dockerfile_uses_the_install_script():
    lines = [l.strip() for l in (ROOT / "Dockerfile").read_text().splitlines()
             if l.strip() and not l.lstrip().startswith("#")]
    assert lines[0] == "FROM debian:12"
    runs = [l for l in lines if l.startswith("RUN")]
    assert runs == ["RUN bash scripts/install.sh --packages && apt-get clean && rm -rf /var/lib/apt/lists/*",
                    "RUN bash scripts/install.sh", "RUN make jit-cache"], \
        "the Dockerfile must install through scripts/install.sh only (then drop apt's caches) and fill the JIT cache"
    copies = [l for l in lines if l.startswith("COPY")]
    assert copies == ["COPY scripts/install.sh scripts/debian-packages.sh scripts/", "COPY . ."], \
        "the packages' layer must depend on the install script alone, so that the engine caches it"
    assert lines[-1] == 'CMD ["make", "demo"]'


def test_readme_opens_with_the_two_commands_and_ci_runs_the_test_command():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```(?:sh|bash)?\n(.*?)```", readme, re.S)
    first = [l for l in blocks[0].splitlines() if l.strip() and not l.startswith("#")]
    assert first == ["make demo", "make test"]
    ci = (ROOT / ".ci" / "run").read_text()
    assert re.search(r"^make test$", ci, re.M)
    makefile = (ROOT / "Makefile").read_text()
    assert "scripts/install.sh" in makefile


def test_readme_container_lines_are_the_ones_the_container_test_runs():
    """scripts/container-test.sh runs the docker lines between the README's
    container markers (docker -> podman), and CI runs the script."""
    readme = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- container:begin -->\n```sh\n(.*?)```\n<!-- container:end -->", readme, re.S).group(1)
    lines = [re.sub(r" *#.*$", "", l) for l in block.splitlines() if l.startswith("docker ")]
    assert len(lines) == 3
    assert lines[0] == "docker build -t fibershell ."
    assert lines[1].startswith("docker run ") and lines[1].endswith(" fibershell")          # the default command
    assert lines[2].endswith("fibershell mpirun --allow-run-as-root --oversubscribe -n 2 .venv/bin/fibershell verify")
    assert all('-v "$PWD/results:/opt/fenics_fibershell/results"' in l for l in lines[1:])
    script = (ROOT / "scripts" / "container-test.sh").read_text()
    assert "<!-- container:begin -->" in script and "<!-- container:end -->" in script
    assert re.search(r"^make container-test\b", (ROOT / ".ci" / "run").read_text(), re.M)
    assert "container-test:" in (ROOT / "Makefile").read_text()
