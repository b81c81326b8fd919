"""No orphans: a run killed while it compiles leaves no process and no
unfinished JIT cache entry behind (issue 39, item 5).

A serial run compiles its forms in forked workers (:mod:`jit`).  Killed during
that compile (Ctrl-C then SIGTERM, or SIGKILL), its workers, their compilers
(gcc, cc1, as) and their half-written ``.c`` files must go with it: before,
the workers lived on, parented to init, for minutes, and a ``.c`` without its
``.c.cached`` made every later run wait the JIT timeout (900 s) for it.
"""
import os
import signal
import subprocess
import sys
import time

import ffcx.codegeneration.jit
import pytest
import ufl
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.discretisation import geometry
from fenics_fibershell.studies import verify

pytestmark = pytest.mark.serial

GONE_WITHIN = 5.0        # seconds after the kill by which every process of the run must be gone


def processes() -> dict:
    """pid -> (ppid, process group, state, start time) of every process."""
    out = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                with open(f"/proc/{entry.name}/stat") as f:
                    stat = f.read()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            out[int(entry.name)] = (int(fields[1]), int(fields[2]), fields[0], int(fields[19]))
    return out


def exe(pid):
    try:
        return os.readlink(f"/proc/{pid}/exe")
    except OSError:
        return None


def descendants(root: int, table: dict) -> set:
    """``(pid, start time)`` of every descendant of ``root``."""
    found, frontier = set(), {root}
    while frontier:
        frontier = {pid for pid, (ppid, *_rest) in table.items() if ppid in frontier} - {p for p, _ in found}
        found |= {(pid, table[pid][3]) for pid in frontier}
    return found


def alive(members, table) -> list:
    """Those of ``members`` (``(pid, start time)``) still running (zombies excepted)."""
    return [pid for pid, start in members if pid in table and table[pid][3] == start and table[pid][2] != "Z"]


def unfinished(cache):
    """Files of the JIT cache ``cache`` that belong to a compile that did not finish."""
    if not cache.is_dir():
        return []
    names = {p.name for p in cache.iterdir()}
    return sorted(n for n in names if n.endswith(".c.lock") or ".c.~" in n
                  or n.endswith(".c") and n + ".cached" not in names)


def start_cold_run(tmp_path):
    """``fibershell run`` of the biaxial benchmark in a session of its own, with
    an empty JIT cache (``XDG_CACHE_HOME``), and the pids of its compile workers
    once at least two of them compile (``(run, workers, every descendant seen)``)."""
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "xdg"))
    run = subprocess.Popen([sys.executable, "-m", "fenics_fibershell.cli", "run",
                            str(verify.BENCHMARKS / "biaxial.toml"), "--out", str(tmp_path / "out")],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    python, seen, compiling_since = exe(run.pid), set(), None
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and run.poll() is None:
        table = processes()
        seen |= descendants(run.pid, table)
        workers = [pid for pid, (ppid, *_rest) in table.items() if ppid == run.pid and exe(pid) == python]
        # a worker with a child of its own (gcc) is compiling
        compiling = len(workers) >= 2 and any(ppid in workers for ppid, *_rest in table.values())
        if compiling and compiling_since is None:
            compiling_since = time.monotonic()
        if compiling_since is not None and time.monotonic() - compiling_since > 0.5:
            return run, workers, seen
        time.sleep(0.05)
    run.kill()
    out, err = run.communicate()
    pytest.fail(f"no two compile workers seen (exit {run.returncode}):\n{err.decode()[-3000:]}")


def assert_nothing_left(run, seen, cache):
    run.wait(timeout=60)
    deadline = time.monotonic() + GONE_WITHIN
    while True:
        table = processes()
        left = alive(seen, table) + [pid for pid, (_, group, state, _) in table.items()
                                     if group == run.pid and state != "Z"]
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    for pid in left:                   # do not leave them to the next test
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    described = {pid: (exe(pid), table.get(pid)) for pid in left}
    assert not left, f"{len(left)} processes of the run alive {GONE_WITHIN} s after it ended: {described}"
    assert unfinished(cache) == [], f"unfinished JIT cache entries left: {unfinished(cache)}"


needs_two_cores = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2,
                                     reason="one core: a serial run compiles in-process, without workers")


@needs_two_cores
def test_interrupted_then_terminated_run_leaves_no_worker_and_no_partial_cache_entry(tmp_path):
    """Ctrl-C, then SIGTERM 0.2 s later (what a user, then a supervisor, sends)
    during the first compile: the workers and their compilers are gone within
    seconds, and the cache holds no unfinished entry."""
    run, workers, seen = start_cold_run(tmp_path)
    run.send_signal(signal.SIGINT)
    time.sleep(0.2)
    if run.poll() is None:
        run.send_signal(signal.SIGTERM)
    assert_nothing_left(run, seen | descendants(run.pid, processes()), tmp_path / "xdg" / "fenics")


@needs_two_cores
def test_killed_run_leaves_no_worker_and_no_partial_cache_entry(tmp_path):
    """SIGKILL to the run during its first compile (no cleanup of its own can
    run): the kernel's parent-death signal stops the workers, which give up
    their compiles themselves."""
    run, workers, seen = start_cold_run(tmp_path)
    seen |= descendants(run.pid, processes())
    run.send_signal(signal.SIGKILL)
    assert_nothing_left(run, seen, tmp_path / "xdg" / "fenics")


def test_a_claim_whose_process_died_is_compiled_afresh_without_waiting(tmp_path):
    """A compiling process SIGKILLed (say by the OOM killer) leaves its ``.c``
    without ``.c.cached``; the next compile of that form sees that its claimer
    is gone and compiles it anew, instead of waiting the JIT timeout."""
    cache = tmp_path / "cache"
    mesh = geometry.rectangle(MPI.COMM_SELF, [0, 0], [1, 1], [2, 2])
    x = ufl.SpatialCoordinate(mesh)
    literal = time.time() % 1e4            # a form no cache holds
    form = compat.expand(ufl.sin(literal * x[0]) * ufl.exp(x[1]) ** 3 * ufl.dx(domain=mesh))
    params = {"cache_dir": str(cache), "timeout": 20}
    pid = os.fork()
    if pid == 0:                        # the claimer: it claims, then compiles until killed
        try:
            ffcx.codegeneration.jit._compile_objects = lambda *args, **kwargs: time.sleep(3600)
            compat.compile_into_cache(form, params)
        finally:
            os._exit(0)
    deadline = time.monotonic() + 120
    while not list(cache.glob("libffcx_forms_*.c")) and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    assert [p for p in cache.glob("libffcx_forms_*.c") if not p.with_suffix(".c.cached").exists()], \
        "the claimer finished before it was killed: nothing tested"
    start = time.monotonic()
    assert compat.compile_into_cache(form, params)          # compiled here, not waited for
    assert time.monotonic() - start < params["timeout"]
    assert unfinished(cache) == []
    assert compat.assemble_scalar(compat.compile_expanded(form, params)) != 0.0
