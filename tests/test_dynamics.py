"""Vibration modes and time integration against closed forms (docs/dynamics.md
derives each reference).

``[modes]`` solves ``K phi = omega^2 M phi`` about the reference or the final
state; ``[dynamics]`` integrates ``M a + R(x, t) = 0`` by generalized-alpha.
The references are the classical linear ones: Euler-Bernoulli beams, Navier's
plate, the taut string with bending stiffness, and generalized-alpha's own
amplification matrix.
"""
import math

import numpy as np
import pytest
from mpi4py import MPI

from fenics_fibershell import compat
from fenics_fibershell.solvers import dynamics, modes, solver
from fenics_fibershell.run.scene import SceneError
from fenics_fibershell.run.simulation import Simulation
from scenes import demo_module, variant

comm = MPI.COMM_WORLD
quiet = {"log": lambda m: None}
BEAM_ROOTS = (1.875104, 4.694091, 7.854757)       # cos(bL) cosh(bL) = -1: the clamped-free beam
EI, L = 100.0, 10.0                                # cantilever_roll.toml: E b t^3 / 12 with b = 1


def beam_omega(n, stiffness, mass_per_length, length):
    """Euler-Bernoulli cantilever: (beta_n L)^2 sqrt(EI / (m L^4))."""
    return BEAM_ROOTS[n] ** 2 * math.sqrt(stiffness / (mass_per_length * length ** 4))


def value_at(function, point):
    """A Function's value at a reference point, on every rank."""
    return next(v for v in comm.allgather(compat.point_value(function, point)) if v is not None)


def out_of_plane(shape, points):
    """A mode shape that moves only along z at ``points``."""
    return all(np.max(np.abs(value_at(shape, p)[:2])) < 1e-6 for p in points)


def test_cantilever_bending_frequencies_against_euler_bernoulli():
    """Koiter strip, L/t = 100, nu = 0, 16 x 1 P3: the first three bending
    frequencies within 0.3% of Euler-Bernoulli (measured 1.6e-7, 4.1e-6, 3.0e-5;
    torsion and in-plane bending modes lie between them)."""
    scene = variant("cantilever_roll.toml", {"boundary[1].M": 0.0,
                                             "modes": {"count": 8, "about": "reference", "rho0": 1.0}})
    sim = Simulation(scene, comm, **quiet)
    omega = sim.run()["modes"]["omega"]
    bending = [k for k, s in enumerate(sim.mode_shapes)
               if out_of_plane(s, ([L, 0.5, 0.0], [5.0, 0.5, 0.0]))
               and abs(value_at(s, [L, 0.0, 0.0])[2] - value_at(s, [L, 1.0, 0.0])[2])
               < 1e-2 * abs(value_at(s, [L, 0.5, 0.0])[2])]            # not torsion
    assert len(bending) >= 3, omega
    for n, k in enumerate(bending[:3]):
        assert abs(omega[k] / beam_omega(n, EI, 1.0, L) - 1) < 3e-3, (n, omega[k])


def test_navier_plate_first_four_modes():
    """Simply supported 1 x 1.5 Kirchhoff plate (nu = 0.3), 8 x 12 P3: the first
    four frequencies pi^2 (m^2/a^2 + n^2/b^2) sqrt(D/rho0) within 0.5% (measured
    3.2e-4, 1.2e-3, 1.2e-3, 2.3e-3; 4.0e-3 .. 2.3e-2 on 4 x 6)."""
    result = Simulation(variant("navier_plate.toml"), comm, **quiet).run()
    D = 1e6 * 0.01 ** 3 / (12 * (1 - 0.3 ** 2))
    navier = sorted(math.pi ** 2 * (m * m + n * n / 1.5 ** 2) * math.sqrt(D) for m in (1, 2, 3) for n in (1, 2, 3))
    for computed, expected in zip(result["modes"]["omega"], navier[:4]):
        assert abs(computed / expected - 1) < 5e-3, (computed, expected)


@pytest.mark.parametrize("beta_g", [1e-4, 1e-3, 1e-2])
def test_inplane_bending_frequency_of_the_fibre_strip(beta_g):
    """The flagship strip (in-plane, fibres along it): its first frequency against
    the beam with EI = 2 mu W^3/12 + beta_g W and mass rho0 W per length, the
    dynamic twin of the demo's static check (measured: see docs/dynamics.md)."""
    from fenics_fibershell.run.scene import load
    from fenics_fibershell.studies.verify import BENCHMARKS
    scene = load(BENCHMARKS.parent / "inplane_bending_strip.toml",
                 {"parameters.beta_g": beta_g, "modes": {"count": 1, "about": "reference", "rho0": 1.0}})
    mu, W, Lx = (scene["parameters"][k] for k in ("mu", "W", "Lx"))
    omega = Simulation(scene, comm, **quiet).run()["modes"]["omega"][0]
    beam = beam_omega(0, 2 * mu * W ** 3 / 12 + beta_g * W, W, Lx)
    assert abs(omega / beam - 1) < 1e-2, (omega, beam)


L_STRIP, W_STRIP = 1.0, 0.2           # prestressed_strip.toml


@pytest.mark.parametrize("beta", [0.05, 1e-6])
def test_prestressed_strip_frequency_rises_with_the_tension(beta):
    """Fibre strip stretched by d/L = 1e-3 between hinged ends, modes about the
    stretched state: omega_1^2 = (pi/L)^2 F/(lambda rho0 W) + (pi/L)^4 beta/rho0,
    F the computed end force; beta = 1e-6 is the string limit (bending 2e-5 of
    the total).  Measured 2.6e-7 (beta = 0.05)."""
    scene = variant("prestressed_strip.toml", {"parameters.beta": beta})
    sim = Simulation(scene, comm, **quiet)
    result = sim.run()
    F, lam = result["outputs"]["F"], 1 + scene["parameters"]["d"]
    string = (math.pi / L_STRIP) ** 2 * F / (lam * W_STRIP)      # rho0 = 1
    expected = math.sqrt(string + (math.pi / L_STRIP) ** 4 * beta)
    transverse = [w for w, s in zip(result["modes"]["omega"], sim.mode_shapes)
                  if out_of_plane(s, ([0.5, 0.1, 0.0], [0.25, 0.05, 0.0]))]
    assert transverse, result["modes"]["omega"]
    assert abs(transverse[0] / expected - 1) < 1e-3, (transverse[0], expected)


def test_linearised_buckling_of_the_clamped_strip_against_euler():
    """compressed_strip.toml (clamped-clamped, nu = 0, pushed to 0.7 eps_cr on the
    straight branch): the buckling load factors times eps / eps_cr are the
    clamped-clamped column's 1, (2 x 4.4934 / 2 pi)^2 = 2.0458 and 4
    (tan(k L/2) = k L/2 for the antisymmetric mode); measured on 16 x 2 P3:
    1.00014, 2.04623, 4.0023 (the straight branch's own O(eps) stiffening
    is the 1.4e-4)."""
    eps, eps_cr = 2.3e-4, math.pi ** 2 * 0.01 ** 2 / 3
    sim = Simulation(variant("compressed_strip.toml", {"modes": {"count": 0, "buckling": 3}}), comm, **quiet)
    result = sim.run()
    factors = np.array(result["buckling"]["load_factor"]) * eps / eps_cr
    antisymmetric = (2 * 4.493409 / (2 * math.pi)) ** 2
    assert np.allclose(factors, [1.0, antisymmetric, 4.0], rtol=1e-3), factors
    assert len(sim.buckling_shapes) == 3


def first_mode_vibration(cells, periods_steps, rho_inf, periods=3, amplitude=1e-3, damping=(0.0, 0.0)):
    """The cantilever started from rest in its first mode (tip deflection
    ``amplitude``): tip deflections over ``periods`` with ``periods_steps`` steps
    per modal period, by generalized-alpha with ``rho_inf`` (None: the
    energy-conserving scheme); returns (times, tips, modal period, energies)."""
    scene = variant("cantilever_roll.toml", {"geometry.cells": [cells, 1], "boundary[1].M": 0.0})
    sim = Simulation(scene, comm, **quiet)
    p = sim.model.problem
    compiled = p.compile(extra=[("mass", compat.expand(modes.mass_form(p, sim.model.value(1.0))))])
    mass = modes.MassMatrix(p, compiled["mass"])
    found = modes.vibration_modes(p, mass, count=1)
    period = 2 * math.pi / found.omega[0]
    phi = found.vectors[0]
    compat.assign_vector(p.state, phi)
    phi.scale(amplitude / value_at(p.displacement(), [L, 0.5, 0.0])[2])
    compat.assign_vector(p.state, phi)
    scheme = {"rho_inf": rho_inf} if rho_inf is not None else {}
    stepper = (dynamics.TimeStepper if scheme else dynamics.EnergyConserving)(
        p, mass, period / periods_steps, periods * period, damping=damping, **scheme, **quiet)
    tips = [amplitude]
    energies = stepper.run(on_step=lambda t: tips.append(value_at(p.displacement(), [L, 0.5, 0.0])[2]))
    stepper.close()
    return np.array(energies["t"]), np.array(tips), period, energies


def measured_period(t, w):
    """Mean spacing of the downward zero crossings (linear interpolation)."""
    crossings = [t[k] - w[k] * (t[k + 1] - t[k]) / (w[k + 1] - w[k]) for k in range(len(w) - 1) if w[k] > 0 >= w[k + 1]]
    return float(np.mean(np.diff(crossings)))


@pytest.mark.parametrize("rho_inf", [1.0, 0.5, None])
def test_free_vibration_period_converges_at_second_order(rho_inf):
    """Started from the first mode: the period agrees with the modal one, its
    error falls by 4 when dt halves (measured rho_inf = 1: 8.2e-3, 2.1e-3 at 20
    and 40 steps per period, the trapezoidal rule's (omega dt)^2/12; the
    energy-conserving scheme (None) is the midpoint rule on a linear problem,
    with the same elongation)."""
    errors = []
    for n in (20, 40):
        t, w, period, _ = first_mode_vibration(8, n, rho_inf)
        errors.append(measured_period(t, w) / period - 1)
    order = math.log2(errors[0] / errors[1])
    assert 1.8 < order < 2.2, errors
    if rho_inf in (1.0, None):
        assert abs(errors[0] / ((2 * math.pi / 20) ** 2 / 12) - 1) < 0.02, errors


def test_numerical_dissipation_follows_the_spectral_radius():
    """rho_inf = 0.5 at 10 steps per period: the energy after 3 periods against
    the amplification matrix's spectral radius, rho(omega dt)^(2 steps)."""
    steps = 10
    t, w, period, energies = first_mode_vibration(8, steps, 0.5)
    scheme = dynamics.GeneralizedAlpha(0.5)
    expected = scheme.spectral_radius(2 * math.pi / steps) ** (2 * 3 * steps)
    measured = energies["total"][-1] / energies["total"][0]
    assert abs(measured / expected - 1) < 0.02, (measured, expected)
    assert measured < 0.99       # it does dissipate


@pytest.mark.parametrize("damping", [(0.02, 0.0), (0.0, 0.05)])
def test_rayleigh_damping_decays_the_mode_as_its_damping_ratio(damping):
    """C = c_M M + c_K K0: the first mode decays as exp(-2 zeta omega t) in energy,
    zeta = c_M / (2 omega) + c_K omega / 2, with rho_inf = 1 (no numerical
    dissipation) at 40 steps per period (measured 0.3437 against 0.3423 for c_M,
    0.7185 against 0.7179 for c_K); the energy balance with the dissipation holds
    to 1e-5 (measured 2e-8, 7e-7)."""
    t, w, period, e = first_mode_vibration(8, 40, 1.0, damping=damping)
    omega = 2 * math.pi / period
    zeta = damping[0] / (2 * omega) + damping[1] * omega / 2
    mechanical = (e["kinetic"][-1] + e["strain"][-1]) / e["total"][0]
    assert abs(mechanical / math.exp(-2 * zeta * omega * t[-1]) - 1) < 1e-2, (mechanical, zeta)
    assert mechanical < 0.9
    assert abs(e["total"][-1] / e["total"][0] - 1) < 1e-5


def test_trapezoidal_rule_has_no_dissipation():
    """rho_inf = 1: the spectral radius is 1 at every omega dt, and the linear free
    vibration keeps its energy to 1e-6 over three periods."""
    scheme = dynamics.GeneralizedAlpha(1.0)
    assert all(abs(scheme.spectral_radius(w) - 1) < 1e-12 for w in (0.1, 1.0, 10.0, 1e3))
    for rho_inf in (0.0, 0.5, 0.9):     # rho_inf is the limit at infinite omega dt
        assert abs(dynamics.GeneralizedAlpha(rho_inf).spectral_radius(1e6) - rho_inf) < 1e-3
    _, _, _, energies = first_mode_vibration(8, 20, 1.0)
    assert abs(energies["total"][-1] / energies["total"][0] - 1) < 1e-6


@pytest.mark.parametrize("history, floor", [
    # the free vibration's solve: 6.4e-3, 2.7e-8, then about 1.8e-11 for 23 iterations
    ([6.38e-3, 2.66e-8, 1.74e-11] + [1.77e-11, 1.44e-11, 1.73e-11, 1.88e-11] * 5 + [1.66e-11, 1.88e-11], True),
    ([1e-2 * 0.5 ** k for k in range(26)], False),                 # converging linearly: not stuck
    ([1e-2, 1e-3] + [5e-4] * 24, False),                           # stuck, but far above any floor
    ([1e-2 * 1.5 ** k for k in range(26)], False),                 # diverging
])
def test_a_solve_that_stopped_at_its_round_off_floor_has_converged(history, floor):
    """``Newton._at_floor``: out of iterations with |F| 1e6 below its start and no
    lower over the last iterations than before them (solver.FLOOR_DROP)."""
    class Stub:
        snes = type("S", (), {"getConvergenceHistory": lambda self: (np.array(history), None)})()
    assert solver.Newton._at_floor(Stub()) is floor


@pytest.mark.parametrize("history, converged", [
    # the roll-up's step from the half circle: the step test at the floor, 1.38e-8 after 1.83e-8
    ([8.77e1, 2.92e4, 2.31e3, 3.13e2, 6.54, 2.89e-4, 1.83e-8, 1.38e-8], True),
    ([1.283e-11, 1.268e-11], True),                                    # a start at the floor already
    # the sheet pulled past its friction limit: |x| = 3.4e16 and the step test held at 2.1e7
    ([1.98e-3, 1.5e-3, 4.0e2, 3.9e5, 1.2e7, 2.11e7], False),
])
def test_the_step_test_converges_only_at_the_smallest_residual(history, converged):
    """``Newton._at_smallest``: a solve ended by |dx| < stol |x| has converged only if
    its last |F| is within solver.STEP_TEST_NOISE of the smallest of the solve."""
    class Stub:
        snes = type("S", (), {"getConvergenceHistory": lambda self: (np.array(history), None)})()
    assert solver.Newton._at_smallest(Stub()) is converged


@pytest.mark.parametrize("h, iterations, grown", [
    (0.25, 4, 0.5),              # an easy step doubles
    (0.25, 9, 0.25 * 4 / 3),     # sqrt(16 / 9)
    (0.25, 16, 0.25),            # 4 easy_iterations: no growth
    (0.25, 22, 0.25),            # never shrinks: only a cut does
    (0.75, 4, 1.0),              # never above dt
])
def test_a_cut_time_step_grows_back_by_its_iterations(h, iterations, grown):
    """``TimeStepper._grown_step``: ``h min(2, sqrt(4 easy / its))`` within ``[h, dt]``.
    A drape's steps take 9-22 iterations whatever their size, so with doubling after
    easy steps only the 12 x 12 drape stayed at half dt after its first cut (160
    steps, 2096 iterations; 90 and 1343 with this rule, docs/draping.md)."""
    class Stub:
        pass
    stub = Stub()
    stub.h, stub.dt, stub.easy_iterations = h, 1.0, 4
    assert abs(dynamics.TimeStepper._grown_step(stub, iterations) - grown) < 1e-15


def large_vibration(scheme, steps_per_period, periods):
    """The cantilever of demos/dynamics/energy_drift.py (flat start, tip speed 1.5):
    (result, largest relative drift of the total energy, total mass 1.M1)."""
    study = demo_module("dynamics/energy_drift.py")
    sim = Simulation(study.scene(steps_per_period, periods, scheme), comm, **quiet)
    result = sim.run()
    e = result["energies"]
    return result, max(abs(v / e["total"][0] - 1) for v in e["total"]), study.total_mass(sim)


def test_areal_density_may_vary_over_the_sheet():
    """rho0 = 1 + x/L per reference area on the 10 x 1 strip: the mass matrix
    carries int rho0 dA = 15 (one step of the motion is enough to build it)."""
    study = demo_module("dynamics/energy_drift.py")
    sim = Simulation(variant("cantilever_vibration.toml", {"dynamics.rho0": "1 + x/L", "dynamics.t_end": 0.8935,
                                                           "output.vtk": False}), comm, **quiet)
    assert sim.run()["status"] == "ok"
    assert abs(study.total_mass(sim) - 15.0) < 1e-12 * 15.0


def test_large_amplitude_vibration_keeps_its_energy_and_mass():
    """The cantilever started flat with a tip speed of 1.5 (it swings to a tip
    deflection of 0.4 L), one period: with rho_inf = 1 the total energy drifts,
    and the drift falls with dt (measured 5.0e-3, 1.3e-3 at T/40, T/80); the
    mass matrix carries int rho0 dA = 10 to round-off."""
    drifts = []
    for steps in (40, 80):
        result, drift, mass = large_vibration("generalized_alpha", steps, 1)
        assert result["status"] == "ok"
        drifts.append(drift)
        assert max(abs(w) for w in result["series"]["tip_w"]) > 0.35 * L
        assert abs(mass - 10.0) < 1e-12 * 10.0, mass
    assert drifts[1] < 0.5 * drifts[0], drifts


def test_energy_conserving_scheme_keeps_the_energy_of_the_large_vibration():
    """The large-amplitude vibration over two periods at dt = T/40: the averaged
    force keeps T + U to 1e-6 (measured 4e-8: the 3-point rule along each step
    is not exact for the bending energy), where the trapezoidal rule drifts by
    more than 1e-4 (measured 1.3e-3; it blows up after 3.5 periods at this step,
    docs/dynamics.md)."""
    conserving, drift, _ = large_vibration("energy_conserving", 40, 2)
    assert conserving["status"] == "ok", conserving["message"]
    assert drift < 1e-6, drift
    assert max(abs(w) for w in conserving["series"]["tip_w"]) > 0.35 * L
    trapezoidal, drift_trapezoidal, _ = large_vibration("generalized_alpha", 40, 2)
    assert trapezoidal["status"] == "ok" and drift_trapezoidal > 1e-4, drift_trapezoidal


FORCED = {"tip_force": {"boundary[1]": {"edge": "right", "type": "traction",
                                        "value": [0.0, 0.0, "0.05 * sin(pi * t / 17.8702)"]}},
          "moving_clamp": {"boundary[0].value": [0.0, 0.0, "0.5 * sin(pi * t / 17.8702)"]}}


def forced_balance(case, scheme, steps_per_period):
    """The cantilever from rest, forced over half its first period (T = 17.87) by a
    time-dependent tip force or a clamp moving along z: the largest change of
    ``T + U - W_ext - W_supports`` relative to the largest ``T + U``."""
    overrides = {"dynamics.displacement": [0.0, 0.0, 0.0], "dynamics.dt": 17.8702 / steps_per_period,
                 "dynamics.t_end": 17.8702 / 2, "output.vtk": False, "dynamics.scheme": scheme, **FORCED[case],
                 **({"dynamics.rho_inf": 1.0} if scheme == "generalized_alpha" else {})}
    result = Simulation(variant("cantilever_vibration.toml", overrides), comm, **quiet).run()
    assert result["status"] == "ok", result["message"]
    e = result["energies"]
    assert max(abs(v) for v in e["external_work" if case == "tip_force" else "support_work"]) > 1e-3
    return max(abs(v - e["total"][0]) for v in e["total"]) / max(k + u for k, u in zip(e["kinetic"], e["strain"]))


@pytest.mark.parametrize("scheme", ["generalized_alpha", "energy_conserving"])
def test_energy_balance_with_a_time_dependent_load_converges_at_second_order(scheme):
    """A tip force P(t) = 0.05 sin(pi t / T): the external work balances T + U up to
    the integrator's O(dt^2) (measured order 2.00 for both schemes over half
    a period: 5.2e-4, 1.3e-4 generalized-alpha, rho_inf = 1; 2.6e-4, 6.4e-5
    energy-conserving, which takes the load at the step's midpoint)."""
    errors = [forced_balance("tip_force", scheme, n) for n in (40, 80)]
    assert 1.8 < math.log2(errors[0] / errors[1]) < 2.2, errors


def test_support_work_closes_the_energy_balance_of_a_moving_clamp():
    """The clamp moving as 0.5 sin(pi t / T) (it starts with a speed: the supports'
    rates come from the prescribed motion): the energy-conserving scheme's
    discrete balance with the supports' work closes to round-off (measured
    4e-9); generalized-alpha's trapezoid of the support forces carries the
    trapezoidal rule's own energy error of the stiff modes the start excites
    (measured 9.8e-4, 2.5e-3 at T/40, T/80, docs/dynamics.md)."""
    assert forced_balance("moving_clamp", "energy_conserving", 40) < 1e-7


def test_a_diverging_step_is_cut_a_bounded_number_of_times():
    """Newton limited to 2 iterations cannot converge the released arc's first
    steps: each try halves the step, at most max_cuts = 2 times, then the run
    fails with a message that says so and keeps the energies up to the last
    converged step (here the initial state)."""
    result = Simulation(variant("cantilever_vibration.toml", {
        "dynamics.max_cuts": 2, "dynamics.t_end": 2.0, "output.vtk": False,
        "solver.options": {"snes_max_it": 2, "snes_atol": 0.0, "snes_rtol": 1e-14, "snes_stol": 0.0}}),
        comm, **quiet).run()
    assert result["status"] == "failed" and "after 2 step cuts" in result["message"], result["message"]
    assert result["energies"]["t"] == [0.0] and result["energies"]["strain"][0] > 4.9    # EI kappa^2 L/2 = 5


def test_dynamics_scene_errors(tmp_path):
    with pytest.raises(SceneError, match=r"dynamics\.rho_inf"):
        variant("cantilever_vibration.toml", {"dynamics.rho_inf": 1.5})
    with pytest.raises(SceneError, match=r"dynamics\.rho0"):
        variant("cantilever_vibration.toml", {"dynamics.rho0": 0.0})
    with pytest.raises(SceneError, match=r"solver\.steps"):
        variant("cantilever_vibration.toml", {"solver.steps": 4})
    with pytest.raises(SceneError, match=r"dynamics\.scheme"):
        variant("cantilever_vibration.toml", {"dynamics.scheme": "newmark"})
    with pytest.raises(SceneError, match=r"dynamics\.rho_inf"):
        variant("cantilever_vibration.toml", {"dynamics.rho_inf": 0.5})          # its scheme is energy_conserving
    with pytest.raises(SceneError, match=r"dynamics\.scheme.*energy\[\d\]"):
        variant("../bias_extension/bias_extension.toml", {"dynamics": {"rho0": 1.0, "dt": 0.1, "t_end": 1.0,
                                                                       "scheme": "energy_conserving"}})
    with pytest.raises(SceneError, match=r"modes\.rho0"):
        variant("navier_plate.toml", {"modes": {"count": 2}})


def test_relaxation_reaches_the_static_rollup():
    """Damped dynamics as a static solver (``[solver.relaxation]``, defaults: 8 steps
    over the ramp, one period of the lowest mode in it, critical damping): the
    full-circle roll-up, which load stepping reaches in one step only after two
    cuts, lands on the load-stepping state (measured 9e-14 in the tip
    displacement), and the static solve from the rested state needs no more
    than a load step does (measured 9 its)."""
    static = Simulation(variant("cantilever_roll.toml"), comm, **quiet).run()
    relaxed = Simulation(variant("cantilever_roll.toml", {"solver": {"relaxation": {}}}), comm, **quiet).run()
    assert static["status"] == relaxed["status"] == "ok", relaxed["message"]
    for key in ("tip_u", "tip_w"):
        assert abs(relaxed["outputs"][key] - static["outputs"][key]) < 1e-9 * L, key
    assert abs(relaxed["outputs"]["clamp_moment"] / static["outputs"]["clamp_moment"] - 1) < 1e-9
    assert relaxed["steps"][-1]["static"] and relaxed["steps"][-1]["newton_iterations"] <= 13
    # the dynamic phase did the work: before the static solve the tip was already near the circle
    assert abs(relaxed["series"]["tip_u"][-2] / static["outputs"]["tip_u"] - 1) < 0.05
    assert relaxed["stability"]["verdict"] == "stable"
    assert relaxed["energies"]["kinetic"][-1] <= 1e-3 * relaxed["energies"]["strain"][-1]


def test_relaxation_reaches_the_static_bias_extension():
    """The bias extension (4 x 8, inextensible fibres by multipliers, beta_g = 1e-4)
    relaxed: the zone means and the clamp force of load stepping (measured 1e-10
    and 5e-10 apart; 94 Newton iterations against 89 in 16 load steps; 6 x 12
    and 8 x 16 in docs/dynamics.md)."""
    study = demo_module("bias_extension/study.py")
    zones = {}
    for method, extra in (("static", {}), ("relaxed", {"solver": {"relaxation": {}}})):
        sim = Simulation(study.scene_with(cells=4, beta_g=1e-4, overrides=extra), comm, **quiet)
        result = sim.run()
        assert result["status"] == "ok", result["message"]
        xi, _, gamma = study.samples(sim)
        zones[method] = {**study.zone_means(xi, gamma), "force": result["outputs"]["force"]}
    for key, value in zones["static"].items():
        assert abs(zones["relaxed"][key] - value) < 1e-6 * max(abs(value), 1.0), (key, zones)


def test_relaxation_scene_errors():
    with pytest.raises(SceneError, match=r"solver\.steps"):
        variant("cantilever_roll.toml", {"solver": {"relaxation": {}, "steps": 4}})
    with pytest.raises(SceneError, match=r"solver\.relaxation\.rho_inf"):
        variant("cantilever_roll.toml", {"solver": {"relaxation": {"rho_inf": 2.0}}})
    with pytest.raises(SceneError, match=r"solver\.relaxation\.ramp"):
        variant("cantilever_roll.toml", {"solver": {"relaxation": {"ramp": 2.0}}})
    with pytest.raises(SceneError, match=r"solver\.relaxation"):
        variant("cantilever_vibration.toml", {"solver": {"relaxation": {}}})
