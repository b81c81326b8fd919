"""Symmetry edges and parametrisation invariance.

* A symmetric half equals the whole: the in-plane bending strip cut along its
  symmetry line, where the fibres' in-plane couple is largest, against the whole
  strip on the mirrored mesh (c1.symmetry_edge is the whole's interior edge
  restricted to mirror-symmetric fields, so the two agree to solver tolerance).
* One physical problem in two parametrisations: the nominal-K_g annulus over
  the Cartesian gmsh mesh (kappa_g^L carries the fibre curvature) and over the
  polar rectangle (the Christoffel part does), both against the axisymmetric
  reference of verify.radial_annulus_reference, at the P3 order.
* The in-plane benchmarks fail when a part of the model they rely on is
  removed: the interior-penalty edge terms, or kappa_g^L.
"""
import math

import ufl
from mpi4py import MPI

from fenics_fibershell.discretisation import c1
from fenics_fibershell.theory import kinematics
from fenics_fibershell.studies import verify
from fenics_fibershell.run.simulation import Simulation
from scenes import variant

comm = MPI.COMM_WORLD
quiet = dict(log=lambda m: None)


def strip(n, whole):
    """The in-plane strip on n (half) x n/4 crossed cells; ``whole`` mirrors it about x = 0."""
    edits = {"geometry.cells": [2 * n if whole else n, n // 4]}
    if whole:
        edits["geometry.corners"] = [[-1.0, 0.0], [1.0, 0.2]]
        edits["boundary[0]"] = {"edge": "left", "type": "clamped"}
    result = Simulation(variant("inplane_strip_half.toml", edits), comm, **quiet).run()
    assert result["status"] == "ok" and result["stability"]["verdict"] == "stable"
    return result["outputs"]


def test_symmetric_half_equals_the_whole_and_converges():
    """Half and whole agree to 1e-10 (measured 1e-14) on every output; the
    centre deflection converges at order 2.8 (P2; 8, 16, 32 cells)."""
    halves = {}
    for n in (8, 16):
        half, whole = strip(n, False), strip(n, True)
        for name in half:
            assert abs(half[name] - whole[name]) <= 1e-10 * abs(whole[name]), (n, name, half[name], whole[name])
        halves[n] = half
    halves[32] = strip(32, False)
    d = [abs(halves[2 * n]["centre_uy"] - halves[n]["centre_uy"]) for n in (8, 16)]
    order = math.log2(d[0] / d[1])
    assert order > 2.0, f"successive differences {d}: order {order:.2f}"


def test_old_symmetry_edge_loses_the_whole(monkeypatch):
    """The former symmetry edge (consistency for every director, penalty on n
    only) fails the comparison, and the stability check flags its half as
    unstable: the unpenalised consistency term for c cost coercivity."""
    def n_only(effect, kin, v, plane_normal, ip, ds):
        nu = ufl.FacetNormal(v.ufl_domain())
        kept = [t for t in effect.penalties if t.director is kin.current.n]
        slope = ufl.grad(v) * nu
        form = c1._consistency(kin.reference.area_ratio * c1.across(c1.double_force(effect, kin), nu), slope) * ds
        for term in kept:
            form += ip.alpha / ip.h * kin.reference.area_ratio * term.stiffness(nu) * ufl.dot(
                term.director, ufl.grad(kin.current.x - kin.reference.x) * nu) * ufl.dot(term.director, slope) * ds
        return form
    whole = strip(8, True)
    monkeypatch.setattr(c1, "symmetry_edge", n_only)
    half = Simulation(variant("inplane_strip_half.toml", {"geometry.cells": [8, 2]}), comm, **quiet).run()
    assert abs(half["outputs"]["centre_uy"] / whole["centre_uy"] - 1) > 1e-4
    assert half["stability"]["verdict"] == "unstable"


def annulus(scene, size):
    sc = variant(scene, {"geometry.cells": [size, size]} if "polar" in scene else {"geometry.options.h": size})
    result = Simulation(sc, comm, **quiet).run()
    assert result["status"] == "ok" and result["stability"]["verdict"] == "stable"
    reference = verify.radial_annulus_reference(sc, 1.0)
    return {k: result["outputs"][k] for k in reference}, reference


def test_two_parametrisations_give_the_same_annulus():
    """Polar rectangle (4, 8 cells) and Cartesian gmsh mesh (h = 0.4, 0.2), P3:
    the error of the mean hoop stretch against the axisymmetric reference falls
    at order > 1.8 in both (measured 2.1 polar, 3.5 Cartesian) to below 1e-7
    (2.8e-8, 3.4e-8); the fine results of the two parametrisations agree to
    2e-6 in every output (measured 6e-8 mean stretch, 9.4e-7 u_mid)."""
    fine = {}
    for scene, sizes in (("annulus_nominal_polar.toml", (4, 8)), ("annulus_nominal.toml", (0.4, 0.2))):
        errors = []
        for size in sizes:
            computed, reference = annulus(scene, size)
            errors.append(abs(computed["mean_stretch"] / reference["mean_stretch"] - 1))
        fine[scene] = computed
        order = math.log2(errors[0] / errors[1])
        assert order > 1.8 and errors[1] < 1e-7, (scene, errors, order)
    a, b = fine.values()
    for name in a:
        assert abs(a[name] / b[name] - 1) < 2e-6, (name, a[name], b[name])


def test_inplane_benchmark_fails_without_the_interior_penalty(monkeypatch):
    """Without the C0-IP edge terms the Cartesian nominal annulus misses its
    reference by far more than its tolerance (measured 3.6e-3 against 1e-7)."""
    monkeypatch.setattr(c1, "interior_edges", lambda *args, **kwargs: 0)
    case = next(c for c in verify.CASES if c.name == "annulus_nominal")
    row = verify.check_case(case, comm)
    assert row["rel_error"] > 100 * case.rtol, row["rel_error"]


def test_inplane_benchmark_depends_on_kappa_g_L(monkeypatch):
    """In the Cartesian parametrisation the fibres' curvature is all kappa_g^L
    (ERRATA item 6): dropping the director-gradient term of bbar_ab (e:bbarab_ok),
    i.e. the straight-fibre formula (e:kg2), fails the case."""
    original = kinematics.Fibre.__init__
    ga, be = ufl.indices(2)

    def straight_fibre_formula(self, *args, **kwargs):
        original(self, *args, **kwargs)
        w = ufl.as_vector(self.l_alpha[ga] * self.Gamma_c[ga, be], be)
        self.bbar_ab = ufl.sym(ufl.outer(self.l_cov, w))
    monkeypatch.setattr(kinematics.Fibre, "__init__", straight_fibre_formula)
    case = next(c for c in verify.CASES if c.name == "annulus_nominal")
    row = verify.check_case(case, comm)
    assert row["rel_error"] > 100 * case.rtol, row["rel_error"]
