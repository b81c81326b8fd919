"""Output and post-processing: UFL quantities at points and as integrals, and
result files and directories written whole or not at all."""
from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import ufl
from mpi4py import MPI

from fenics_fibershell import compat

# Points inside the reference triangle (none on an edge): values there are
# unambiguous whichever side of an inter-element edge they would fall on.
INTERIOR_POINTS = np.array([[1 / 3, 1 / 3], [0.2, 0.6], [0.6, 0.2], [0.15, 0.15]])


def values_at_points(expr, mesh, points=INTERIOR_POINTS):
    """``(xi, values)`` of ``expr`` at ``points`` of every local cell.

    ``xi`` has shape ``(m, 2)`` (parameter coordinates) and ``values`` shape
    ``(m,) + expr.ufl_shape`` with ``m = cells * points``.
    """
    xi = ufl.SpatialCoordinate(mesh)
    coords = compat.evaluate_at_reference_points(xi, mesh, points)
    values = compat.evaluate_at_reference_points(expr, mesh, points)
    m = coords.shape[0] * coords.shape[1]
    return coords.reshape(m, 2), values.reshape((m,) + tuple(expr.ufl_shape))


def triangle_lattice(n: int) -> np.ndarray:
    """The ``(n+1)(n+2)/2 - 3n`` points of an ``n``-lattice strictly inside the
    reference triangle: dense, edge-free sampling of fields (e.g. profiles)."""
    return np.array([[i / n, j / n] for i in range(1, n) for j in range(1, n - i)])


def gather(comm, array) -> np.ndarray:
    """Concatenation of every rank's ``array`` along axis 0, on every rank."""
    return np.concatenate(comm.allgather(np.asarray(array)))


def evaluate(mesh, expressions: dict, points=INTERIOR_POINTS):
    """Evaluate many UFL expressions in one compiled kernel.

    Returns ``(xi, values)`` with ``values[name]`` of shape ``(m,) + shape``.
    """
    names = list(expressions)
    flat, shapes = [], []
    for name in names:
        e = expressions[name]
        shape = tuple(e.ufl_shape)
        shapes.append(shape)
        flat += [e[idx] for idx in np.ndindex(*shape)] if shape else [e]
    xi, stacked = values_at_points(ufl.as_vector(flat), mesh, points)
    values, start = {}, 0
    for name, shape in zip(names, shapes):
        size = int(np.prod(shape)) if shape else 1
        values[name] = stacked[:, start:start + size].reshape((-1,) + shape)
        start += size
    return xi, values


def integral(expr, mesh, quadrature_degree: int = 8, weight=1.0):
    """Global ``int expr * weight d xi`` over the parameter domain.

    Pass ``weight = Surface.area_ratio`` for an integral over the surface.
    """
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": quadrature_degree})
    return compat.assemble_scalar(expr * weight * dx)


def global_max(comm, local_values) -> float:
    """Max over all ranks of ``local_values`` (0 for an empty local array)."""
    local = float(np.max(local_values)) if np.size(local_values) else 0.0
    return comm.allreduce(local, op=MPI.MAX)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _as_created(path, directory: bool) -> None:
    """Give a ``mkstemp``/``mkdtemp`` file (0600) or folder (0700) the mode an
    ordinary ``open``/``mkdir`` would (0666/0777 less the umask): results are for
    the user's other tools, and a container writes them into a mounted folder
    that the host user must be able to read."""
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def markdown_table(header, rows) -> str:
    """A markdown table of the column titles ``header`` and the ``rows`` (lists of cell strings)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows]) + "\n"


def write_atomic(path, data: bytes | str, comm=None) -> None:
    """Write ``path`` whole or not at all (temporary file, then rename), on rank 0."""
    if comm is not None and comm.rank != 0:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, mode) as f:
            f.write(data)
        _as_created(tmp, directory=False)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_json(path, obj, comm=None) -> None:
    """Atomic, indented JSON on rank 0."""
    write_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n", comm)


def save_figure_atomic(fig, path, comm=None) -> None:
    """Save a matplotlib figure atomically on rank 0."""
    if comm is not None and comm.rank != 0:
        return
    buffer = io.BytesIO()
    fig.savefig(buffer, format=Path(path).suffix.lstrip(".") or "png", dpi=130, bbox_inches="tight")
    write_atomic(path, buffer.getvalue())


def save_dofs_figure(fig, axes, path, ylabels) -> None:
    """Finish log-log plots against dofs (axis labels, grid, legend), save ``fig``
    atomically and close it; ``ylabels`` one per axis."""
    import matplotlib.pyplot as plt
    for ax, ylabel in zip(axes, ylabels):
        ax.set_xlabel("dofs")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)


@contextmanager
def atomic_directory(path, comm: MPI.Comm = MPI.COMM_WORLD):
    """Yield a staging directory that replaces ``path`` only if the block succeeds.

    All ranks write into the same staging directory (created by rank 0 next to
    ``path``); on error it is removed and ``path`` is left as it was.
    """
    path = Path(path).resolve()
    staging = None
    if comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        staging = tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.staging.")
        _as_created(staging, directory=True)
    staging = Path(comm.bcast(staging, root=0))
    ok = False
    try:
        yield staging
        ok = True
    finally:
        ok = comm.allreduce(ok, op=MPI.LAND)
        if comm.rank == 0:
            if ok:
                if path.exists():
                    old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.old."))
                    path.rename(old / path.name)
                    staging.rename(path)
                    shutil.rmtree(old)
                else:
                    staging.rename(path)
            else:
                shutil.rmtree(staging, ignore_errors=True)
        comm.barrier()
