"""Scene variants for tests: a stored scene with some values overridden."""
from fenics_fibershell import verify
from fenics_fibershell.scene import load


def variant(name, overrides=None):
    """``demos/benchmarks/<name>`` (or a path relative to it) loaded with
    ``overrides`` (dotted keys, see :func:`fenics_fibershell.scene.load`)."""
    return load(verify.BENCHMARKS / name, overrides)
