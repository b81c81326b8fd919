"""The stability check of converged states (fenics_fibershell.solvers.stability).

A compressed Koiter strip held on its straight branch: the number of negative
eigenvalues of the tangent must count the Euler modes below the applied
strain (clamped-clamped plate strip, eps_cr = pi^2 t^2 / (3 L^2) and the
second mode at 8.18/4 eps_cr), and the run must warn once it is past the first.
A constrained (Lagrange-multiplier) state is stable with one negative
eigenvalue per multiplier dof.
"""
import math

import pytest
from mpi4py import MPI

from fenics_fibershell.studies import verify
from fenics_fibershell.run.scene import load
from fenics_fibershell.run.simulation import Simulation
from scenes import variant

comm = MPI.COMM_WORLD


@pytest.mark.parametrize("factor, modes", [(0.97, 0), (1.03, 1), (2.0, 1), (2.1, 2)])
def test_negative_eigenvalues_count_the_euler_modes(factor, modes):
    scene = load(verify.BENCHMARKS / "compressed_strip.toml")
    koiter = scene["energy"][0]
    eps_cr = math.pi ** 2 * koiter["thickness"] ** 2 / (3 * scene["parameters"]["L"] ** 2)
    result = Simulation(variant("compressed_strip.toml", {"parameters.eps": factor * eps_cr}), comm,
                        log=lambda m: None).run()
    assert result["status"] == "ok"
    # the straight branch: homogeneous compression, end force W (1 - eps) C E_11 with
    # the Green strain E_11 = ((1 - eps)^2 - 1)/2 and C = E t
    eps, C, W = factor * eps_cr, koiter["E"] * koiter["thickness"], scene["geometry"]["corners"][1][1]
    straight = W * (1 - eps) * C * (1 - (1 - eps) ** 2) / 2
    assert abs(abs(result["outputs"]["end_force"]) / straight - 1) < 1e-8
    stability = result["stability"]
    assert stability["negative"] == modes and stability["zero"] == 0
    assert stability["verdict"] == ("unstable" if modes else "stable")
    assert bool(result["warnings"]) == bool(modes)
    if modes:
        assert "unstable" in result["warnings"][0]


def test_constrained_state_is_stable_with_one_negative_per_multiplier():
    result = Simulation(load(verify.BENCHMARKS / "inextensible.toml"), comm, log=lambda m: None).run()
    stability = result["stability"]
    assert stability["expected_negative"] > 0
    assert stability["negative"] == stability["expected_negative"]
    assert stability["verdict"] == "stable" and not result["warnings"]
