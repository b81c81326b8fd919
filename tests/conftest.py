import logging

import numpy as np
import pytest
from mpi4py import MPI

from fenics_fibershell import compat

logging.getLogger().setLevel(logging.WARNING)   # cffi build chatter at JIT time
compat.initialise()


def pytest_collection_modifyitems(config, items):
    if MPI.COMM_WORLD.size > 1:
        skip = pytest.mark.skip(reason="serial-only test under mpirun")
        for item in items:
            if "serial" in item.keywords:
                item.add_marker(skip)


def max_rel_error(computed, expected, scale=None, comm=MPI.COMM_WORLD):
    """Global max of |computed - expected| / scale, scale = max |expected| (or 1 where it is 0)."""
    computed, expected = np.asarray(computed, float), np.asarray(expected, float)
    local_scale = float(np.max(np.abs(expected))) if expected.size else 0.0
    if scale is None:
        scale = comm.allreduce(local_scale, op=MPI.MAX) or 1.0
    local = float(np.max(np.abs(computed - expected))) if computed.size else 0.0
    return comm.allreduce(local, op=MPI.MAX) / scale


@pytest.fixture
def check():
    """check(name, computed, expected, rtol): assert with a message naming the quantity."""
    def _check(name, computed, expected, rtol=1e-10, scale=None):
        err = max_rel_error(computed, np.broadcast_to(expected, np.shape(computed)), scale)
        assert err <= rtol, f"{name}: relative error {err:.3e} > {rtol:.1e}"
        return err
    return _check
