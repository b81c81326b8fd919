"""Compiling the forms: the JIT cache filled once, shared out over the MPI ranks.

FFCx plus gcc is the largest fixed cost of a run (a minute cold for the full
model).  Each distinct form is compiled once, the largest first, and under MPI
the ranks take different forms, so that the compile is shared out instead of
done on rank 0 while the others wait.  A serial run shares it out over the
cores instead, in forked worker processes.
"""
from __future__ import annotations

import ctypes
import multiprocessing.connection
import os
import shutil
import signal
import sys
import tempfile
import time
import traceback

import ufl
import ufl.corealg.traversal

from fenics_fibershell import compat


def fill_cache(ufl_forms, comm, jit_params=None, workers=None) -> list:
    """Compile expanded ``ufl_forms`` into the JIT cache, shared out over the ranks.

    DOLFINx compiles every form on rank 0 while the other ranks wait (busy, in
    an MPI reduction).  Here forms with equal signatures are compiled once, the
    largest first; each rank takes the next unclaimed one (an exclusive claim
    file in a directory all ranks see), compiles it alone and waits for the
    others without spinning.  Afterwards every rank loads every form from the
    cache.  A serial run (one rank) compiles in ``workers`` forked processes
    instead (default: one per core it may use), which take the forms in the
    same order.  Returns ``(seconds, compiled)`` per form, the same on every
    rank; ``compiled`` is False for a form found in the cache (warm) and for a
    repeat of an earlier form of the list (it is charged to the first).
    """
    with compat.terminate_cleanly():       # SIGTERM unwinds: workers stopped, claims given up
        return _fill_cache(ufl_forms, comm, jit_params, workers)


def _fill_cache(ufl_forms, comm, jit_params, workers) -> list:
    unique = {}
    for form in ufl_forms:
        unique.setdefault(form.signature(), form)
    order = sorted(unique, key=lambda sig: -_size(unique[sig]))
    workers = min(len(os.sched_getaffinity(0)) if workers is None else workers, len(order))
    if comm.size == 1 and workers > 1:
        done = dict(zip(order, _compile_forked([unique[sig] for sig in order], jit_params, workers)))
        return [done.pop(form.signature(), (0.0, False)) for form in ufl_forms]
    claims = None
    if comm.size > 1 and comm.rank == 0:
        cache = compat.jit_cache_dir()
        cache.mkdir(parents=True, exist_ok=True)
        claims = tempfile.mkdtemp(prefix="claims-", dir=cache)
    claims = comm.bcast(claims, root=0)
    mine = {}
    try:
        for k, signature in enumerate(order):
            if claims is not None:
                try:
                    os.close(os.open(os.path.join(claims, str(k)), os.O_CREAT | os.O_EXCL))
                except FileExistsError:
                    continue
            mine[signature] = _timed_compile(unique[signature], jit_params)
    except BaseException:
        if claims is not None and comm.rank == 0:
            shutil.rmtree(claims, ignore_errors=True)
        raise
    if claims is not None:
        idle_barrier(comm)
        if comm.rank == 0:
            shutil.rmtree(claims, ignore_errors=True)
    done = {}
    for part in comm.allgather(mine):
        done.update(part)
    # a form equal to an earlier one (the second family of an effect) costs nothing
    return [done.pop(form.signature(), (0.0, False)) for form in ufl_forms]


def _timed_compile(form, jit_params) -> tuple:
    """``(seconds, compiled)`` of :func:`compat.compile_into_cache`."""
    start = time.perf_counter()
    compiled = compat.compile_into_cache(form, jit_params)
    return time.perf_counter() - start, compiled


_forked_forms = []     # what the forked workers compile: they inherit it, nothing is pickled

# Linux prctl(2) options
_PR_SET_PDEATHSIG, _PR_SET_NAME = 1, 15
WORKER_NAME = b"fibershell-jit"       # the workers' name in ps and /proc/<pid>/comm
STOP_GRACE = 5.0                      # seconds a worker has to give up its compile before SIGKILL


def _compile_forked(forms, jit_params, workers) -> list:
    """:func:`_timed_compile` of each form in ``workers`` forked processes, which
    take the next form as they finish one.  The workers neither call MPI nor
    run its exit handlers (the parent rank owns MPI).

    The workers end with their parent, however it ends: it stops them (SIGTERM,
    then SIGKILL) when it leaves by an exception (a compile error, Ctrl-C, or
    SIGTERM under :func:`compat.terminate_cleanly`), and the kernel sends them
    SIGTERM if it dies (``PR_SET_PDEATHSIG``).  A worker stopped so gives up
    its compile (:mod:`compat`'s claims: its gcc killed, its partial cache
    files removed)."""
    _forked_forms[:] = [(form, jit_params) for form in forms]
    procs = {}                     # worker pid -> the parent's end of its pipe
    try:
        results = _run_workers(procs, len(forms), workers)
    except BaseException:
        with compat.signals_deferred():
            _stop(procs)
            compat.discard_dead_claims(compat.jit_cache_dir(jit_params))
        raise
    finally:
        _forked_forms.clear()
    return results


def _run_workers(procs: dict, count: int, workers: int) -> list:
    parent = os.getpid()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()                 # else the children's copies of the buffers may be written twice
    for _ in range(workers):
        mine, theirs = multiprocessing.connection.Pipe()
        signal.pthread_sigmask(signal.SIG_BLOCK, compat._SIGNALS)    # until each side has its handlers
        try:
            pid = os.fork()
            if pid == 0:               # the worker: it never returns from here
                code = 1
                try:
                    mine.close()
                    _worker(theirs, parent, list(procs.values()))
                    code = 0
                finally:
                    os._exit(code)
            procs[pid] = mine
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, compat._SIGNALS)
        theirs.close()
    results = [None] * count
    tasks = iter(range(count))
    busy = {}                      # connection -> worker pid
    for pid, conn in procs.items():
        k = next(tasks, None)
        conn.send(k)
        if k is not None:
            busy[conn] = pid
    while busy:
        for conn in multiprocessing.connection.wait(list(busy)):
            pid = busy.pop(conn)
            try:
                k, result, error = conn.recv()
            except (EOFError, OSError):
                raise RuntimeError(f"JIT compile worker {pid} ended without its result") from None
            if error is not None:
                raise error
            results[k] = result
            k = next(tasks, None)
            conn.send(k)
            if k is not None:
                busy[conn] = pid
    for pid in list(procs):        # each has been sent None: it exits
        os.waitpid(pid, 0)
        procs.pop(pid).close()
    return results


def _worker(conn, parent: int, others) -> None:
    """A forked compile worker: SIGTERM (its parent's stop, or the kernel's when
    the parent dies) unwinds it; SIGINT is its parent's to act on."""
    for other in others:
        other.close()
    signal.signal(signal.SIGTERM, _raise_terminated)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    _prctl(_PR_SET_NAME, ctypes.c_char_p(WORKER_NAME))
    signal.pthread_sigmask(signal.SIG_UNBLOCK, compat._SIGNALS)
    if os.getppid() != parent:         # the parent died before PDEATHSIG was set
        return
    try:
        while (k := conn.recv()) is not None:
            try:
                conn.send((k, _timed_compile(*_forked_forms[k]), None))
            except Exception as e:
                e.add_note(f"(in JIT compile worker {os.getpid()})\n{traceback.format_exc()}")
                try:
                    conn.send((k, None, e))
                except Exception:        # not picklable
                    conn.send((k, None, RuntimeError(f"{type(e).__name__}: {e}\n{traceback.format_exc()}")))
    except (compat.Terminated, EOFError, OSError):
        pass


def _raise_terminated(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise compat.Terminated()


def _prctl(option: int, value) -> None:
    """Linux prctl(2), where libc has it (elsewhere nothing)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(option, value, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _stop(procs: dict) -> None:
    """SIGTERM to each worker; SIGKILL to those still alive after STOP_GRACE;
    every one reaped."""
    for pid in procs:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + STOP_GRACE
    alive = set(procs)
    while alive:
        for pid in list(alive):
            try:
                if os.waitpid(pid, os.WNOHANG)[0]:
                    alive.discard(pid)
            except ChildProcessError:
                alive.discard(pid)
        if alive and time.monotonic() > deadline:
            for pid in alive:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                try:
                    os.waitpid(pid, 0)
                except ChildProcessError:
                    pass
            alive.clear()
        elif alive:
            time.sleep(0.02)
    for conn in procs.values():
        conn.close()
    procs.clear()


def _size(form) -> int:
    """Distinct nodes of a form's expression graphs: a proxy for its compile time."""
    return sum(sum(1 for _ in ufl.corealg.traversal.unique_pre_traversal(i.integrand())) for i in form.integrals())


def idle_barrier(comm, poll=0.02) -> None:
    """An MPI barrier that sleeps while it waits (``comm.Barrier`` spins a core)."""
    request = comm.Ibarrier()
    while not request.Test():
        time.sleep(poll)
