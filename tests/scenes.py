"""Scene variants for tests: a stored scene with some lines replaced."""
import re
from pathlib import Path

from mpi4py import MPI

from fenics_fibershell import verify


def variant(tmp_path, name, **replacements):
    """Copy ``demos/benchmarks/<name>`` (or a path relative to it) with lines
    replaced (regex -> text, each matching once); returns the new file's path
    (one file per rank)."""
    text = (verify.BENCHMARKS / name).read_text()
    for pattern, new in replacements.items():
        text, n = re.subn(pattern, new.replace("\\", "\\\\"), text, flags=re.M)
        assert n == 1, pattern
    path = tmp_path / f"{MPI.COMM_WORLD.rank}-{Path(name).name}"
    path.write_text(text)
    return path
