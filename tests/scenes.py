"""Scene variants for tests: a stored scene with some values overridden; demo
scripts imported as modules."""
import importlib.util

from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import load


def variant(name, overrides=None):
    """``demos/benchmarks/<name>`` (or a path relative to it) loaded with
    ``overrides`` (dotted keys, see :func:`fenics_fibershell.run.scene.load`)."""
    return load(verify.BENCHMARKS / name, overrides)


def demo_module(name):
    """A demo script under ``demos/`` imported as a module (its ``main`` not run)."""
    spec = importlib.util.spec_from_file_location(name.replace("/", "_")[:-3], verify.BENCHMARKS.parent / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
