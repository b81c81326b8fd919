"""Compiling the forms: the JIT cache filled once, shared out over the MPI ranks.

FFCx plus gcc is the largest fixed cost of a run (a minute cold for the full
model).  Each distinct form is compiled once, the largest first, and under MPI
the ranks take different forms, so that the compile is shared out instead of
done on rank 0 while the others wait.  A serial run shares it out over the
cores instead, in forked worker processes.
"""
from __future__ import annotations

import multiprocessing
import os
import shutil
import tempfile
import time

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
    for k, signature in enumerate(order):
        if claims is not None:
            try:
                os.close(os.open(os.path.join(claims, str(k)), os.O_CREAT | os.O_EXCL))
            except FileExistsError:
                continue
        mine[signature] = _timed_compile(unique[signature], jit_params)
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


def _compile_forked_one(k: int) -> tuple:
    return _timed_compile(*_forked_forms[k])


def _compile_forked(forms, jit_params, workers) -> list:
    """:func:`_timed_compile` of each form in ``workers`` forked processes, which
    take the next form as they finish one.  The workers neither call MPI nor
    run its exit handlers (the parent rank owns MPI)."""
    _forked_forms[:] = [(form, jit_params) for form in forms]
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            return pool.map(_compile_forked_one, range(len(forms)), chunksize=1)
    finally:
        _forked_forms.clear()


def _size(form) -> int:
    """Distinct nodes of a form's expression graphs: a proxy for its compile time."""
    return sum(sum(1 for _ in ufl.corealg.traversal.unique_pre_traversal(i.integrand())) for i in form.integrals())


def idle_barrier(comm, poll=0.02) -> None:
    """An MPI barrier that sleeps while it waits (``comm.Barrier`` spins a core)."""
    request = comm.Ibarrier()
    while not request.Test():
        time.sleep(poll)
