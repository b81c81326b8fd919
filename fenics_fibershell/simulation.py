"""Run a scene: build the problem it describes, walk the load path, write the results.

Only the energy terms a scene names are built, so only their forms are
compiled.  Results go to one directory, written whole or not at all:
``result.json``, ``load_curves.png`` and ``fields/*.pvd`` (VTK Lagrange cells).
"""
from __future__ import annotations

import math
import resource
import time
from pathlib import Path

import numpy as np
import ufl
from mpi4py import MPI

from . import compat, geometry, modes, postprocess
from .kinematics import direction_at_angle
from .problem import ShellProblem
from .dynamics import EnergyConserving, Relaxation, TimeStepper
from .solver import LoadStepper, StepFailed
from .energy import TERMS, TermError, term_moduli
from .contact import PENALTY_FACTOR, SLIP_REGULARISATION, ForceDrive, Tool
from .outputs import Outputs
from .scene import EDGE_COMPONENTS, Expressions, Scene, SceneError


def _log(comm, message):
    if comm.rank == 0:
        print(message, flush=True)


def build_mesh(scene: Scene, comm):
    """``(mesh, facet_tags, edges)`` with ``edges`` mapping names to facet tags."""
    g = scene["geometry"]
    if g["mesh"] == "rectangle":
        p0, p1 = g["corners"]
        mesh = geometry.rectangle(comm, p0, p1, g["cells"], g["diagonal"])
        tags = compat.tag_rectangle_edges(mesh, p0, p1)
        return mesh, tags, {"left": 1, "right": 2, "bottom": 3, "top": 4}
    try:
        if g["mesh"].startswith("msh:"):
            mesh, _, tags, names = geometry.from_msh_file(scene.path.parent / g["mesh"][4:], comm)
        else:
            mesh, _, tags, names = geometry.from_gmsh_script(g["mesh"][5:], comm, **g["options"])
    except geometry.MeshError as e:
        raise SceneError(scene.path, "geometry.mesh", str(e)) from None
    missing = [e for e in g["edges"] if e not in names]
    if missing:
        raise SceneError(scene.path, "geometry.edges", f"the mesh has no edge(s) {missing} (it has {sorted(names)})")
    return mesh, tags, {e: names[e] for e in g["edges"]}


def switched_off(entry, parameters: dict) -> bool:
    """True for an energy entry whose switching stiffnesses (its declaration's
    ``switch``) are all zero: it is never built.  A zero expression is kept."""
    def zero(v):
        if isinstance(v, list):
            return all(zero(x) for x in v)
        if isinstance(v, str):
            return v in parameters and parameters[v] == 0
        return v == 0
    keys = TERMS[entry["term"]].switch
    return bool(keys) and all(zero(entry[k]) for k in keys)


def peak_memory_mib(comm) -> dict:
    """Peak resident memory (MiB) of the largest rank and summed over ranks."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024     # kB on Linux
    return {"max_rank": comm.allreduce(peak, op=MPI.MAX), "total": comm.allreduce(peak, op=MPI.SUM)}


def reference_map(scene: Scene, expr: Expressions, constants=None):
    g = scene["geometry"]
    if g["map"] == "cylinder":
        return geometry.cylinder(g["radius"])
    if g["map"] == "sphere":
        return geometry.sphere(g["radius"])
    if g["map"] == "linear":
        return lambda xi: ufl.as_matrix([[expr.ufl(v, xi, None, constants) for v in row] for row in g["matrix"]]) * xi
    return {"plane": geometry.plane, "polar": geometry.polar}[g["map"]]


class Simulation:
    """A scene turned into a :class:`ShellProblem` with its outputs."""

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD, log=None):
        compat.initialise()
        self.scene, self.comm = scene, comm
        self.log = log or (lambda m: _log(comm, m))
        start = time.perf_counter()
        self.mesh, self.facet_tags, self.edges = build_mesh(scene, comm)
        mesh_time = time.perf_counter() - start
        d = scene["discretisation"]
        self.expr = Expressions(scene.path, scene["parameters"])
        # the parameters as Constants: changing one never recompiles a form
        self.parameters = {k: compat.constant(self.mesh, v) for k, v in scene["parameters"].items()}
        # one Lagrange multiplier field per family of a term that asks for them:
        # family name -> (index, element)
        fields = [field for e in scene["energy"] if TERMS[e["term"]].multipliers
                  and not switched_off(e, scene["parameters"]) for field in TERMS[e["term"]].multipliers(e, d["degree"])]
        self.multipliers = {name: (k, element) for k, (name, element) in enumerate(fields)}
        p = self.problem = ShellProblem(self.mesh, self.facet_tags, self.edges,
                                        reference_map(scene, self.expr, self.parameters),
                                        degree=d["degree"], quadrature_degree=d["quadrature_degree"],
                                        alpha=d["penalty"], interior_penalty=d["interior_penalty"],
                                        multipliers=[element for _, element in self.multipliers.values()])
        p.timings.mesh = mesh_time
        self.family_index = {f["name"]: k for k, f in enumerate(scene["fibres"])}
        self._check_directions()
        p.kinematics([self._direction(f) for f in scene["fibres"]])
        self.skipped = []
        for k, entry in enumerate(scene["energy"]):
            if switched_off(entry, scene["parameters"]):
                self.skipped.append(f"energy[{k}] ({entry['term']})")
                continue
            try:
                effects = TERMS[entry["term"]].build(self, entry)
            except TermError as e:
                raise SceneError(scene.path, f"energy[{k}].{e.key}", str(e)) from None
            for effect in effects:
                p.add_effect(effect)
        if not p.effects:
            raise SceneError(scene.path, "energy", "every energy term has zero stiffness: nothing to solve")
        if scene["solver"]["newton"] == "mip":
            p.use_mip()
        self._boundary()
        self.tool_settings = self._tools()
        self.outputs = Outputs(scene, self.problem, self._quantity)
        self.snapshots = []                 # (t, displacement) of a dynamic run, for VTK
        self.mode_shapes, self.buckling_shapes = [], []

    # -- scene -> model ------------------------------------------------------------
    def value(self, v):
        """UFL value of a scene number or expression.  Numbers and expressions of
        the parameters alone (``"warp + 90"``) become Constants, so that terms
        differing only in such values (e.g. the same effect on two families at
        different angles) share one compiled kernel."""
        if self.expr.is_constant(v):
            return compat.constant(self.mesh, self.expr.number(v))
        return self.expr.ufl(v, self.problem.xi, self.problem.t, self.parameters)

    def _check_directions(self):
        """A fibre direction given by expressions must not vanish (nor be NaN)
        anywhere on the mesh: ``L = D / |D|`` would divide by zero."""
        points = compat.sample_points(self.mesh)
        for k, f in enumerate(self.scene["fibres"]):
            if "direction" not in f:
                continue
            D = np.array([self.expr.at_points(c, points) for c in f["direction"]])
            length = np.where(np.isfinite(D).all(axis=0), np.hypot(*D), 0.0)
            worst = int(np.argmin(length)) if len(length) else None
            local = (length[worst], *points[worst]) if worst is not None else (np.inf, 0.0, 0.0)
            bad = min(self.comm.allgather(local))
            if not bad[0] > 1e-12 * self.comm.allreduce(float(np.max(length, initial=0.0)), op=MPI.MAX):
                raise SceneError(self.scene.path, f"fibres[{k}].direction",
                                 f"{f['direction']} vanishes (or is not a number) at (x, y) = "
                                 f"({bad[1]:.6g}, {bad[2]:.6g}) on the mesh: a fibre direction must be "
                                 "non-zero everywhere")

    def _direction(self, f):
        if "direction" in f:
            return ufl.as_vector([self.value(c) for c in f["direction"]])
        from .kinematics import Surface
        return direction_at_angle(Surface(self.problem.X), self.value(f["angle"]) * math.pi / 180)

    # -- what an energy term's builder sees (energy.declare) ------------------------
    @property
    def kin(self):
        return self.problem.kin

    @property
    def degree(self) -> int:
        """The displacement's Lagrange degree."""
        return self.problem.degree

    def family(self, name) -> int:
        return self.family_index[name]

    def fibres(self, names) -> list:
        """``[(name, Fibre)]`` of the named families."""
        return [(n, self.problem.kin.fibres[self.family_index[n]]) for n in names]

    def number(self, v) -> float:
        """A scene stiffness (a number or the name of a ``[parameters]`` entry) as a float."""
        return float(self.scene["parameters"][v]) if isinstance(v, str) else float(v)

    def multiplier(self, name):
        """The Lagrange-multiplier field of family ``name``."""
        return self.problem.q[self.multipliers[name][0]]

    def multiplier_anchor(self, name):
        """The proximal anchor of family ``name``'s multiplier (:meth:`ShellProblem.multiplier_anchor`)."""
        return self.problem.multiplier_anchor(self.multipliers[name][0])

    @property
    def proximal_factor(self):
        """The proximal step ``s`` of the multipliers (a Constant the solver sets)."""
        return self.problem.proximal_factor

    def _boundary(self):
        p = self.problem
        if self.scene["discretisation"]["in_plane"]:
            p.fix_component_everywhere(2)
        for b in self.scene["boundary"]:
            kind, edge = b["type"], b["edge"]
            if kind == "displacement":
                for c, v in b["components"].items():
                    if self.scene["discretisation"]["in_plane"] and c == "z":
                        continue
                    p.prescribe(edge, EDGE_COMPONENTS[c], self.value(v))
            elif kind == "clamped":
                p.clamp(edge, ufl.as_vector([self.value(v) for v in b["value"]]))
            elif kind == "symmetry":
                p.symmetry(edge, EDGE_COMPONENTS[b["component"]])
            elif kind == "traction":
                p.traction(edge, ufl.as_vector([self.value(v) for v in b["value"]]))
            else:
                director = (self.kin.current.n if b["director"] == "normal"
                            else self.kin.fibres[self.family_index[b["director"]]].c)
                p.edge_moment(edge, self.value(b["M"]), director)
        loads = self.scene["loads"]
        if loads["pressure"] != 0.0:
            p.pressure(self.value(loads["pressure"]))
        if any(v != 0.0 for v in loads["body_force"]):
            p.body_force(ufl.as_vector([self.value(v) for v in loads["body_force"]]))

    def _tools(self) -> dict:
        """Add the scene's rigid tools (:mod:`contact`; none: no contact form exists);
        returns each one's penalty (force/length^3) and smoothing (length).

        ``"auto"`` penalty: ``PENALTY_FACTOR (k_m / h^2 + k_b / h^4)`` from the
        largest membrane and bending moduli of the built terms and the mean cell
        size ``h``; ``"auto"`` slip regularisation: ``SLIP_REGULARISATION h``."""
        specs, p = self.scene["tools"], self.problem
        if not specs:
            return {}
        h = p.mean_cell_size()
        moduli = [term_moduli(self, e) for e in self.scene["energy"] if not switched_off(e, self.scene["parameters"])]
        membrane, bending = max(m for m, _ in moduli), max(b for _, b in moduli)
        settings = {}
        for k, spec in enumerate(specs):
            penalty = spec["penalty"]
            if penalty == "auto":
                penalty = PENALTY_FACTOR * (membrane / h ** 2 + bending / h ** 4)
                if penalty == 0.0:
                    raise SceneError(self.scene.path, f"tools[{k}].penalty", "\"auto\" found no membrane or "
                                     "bending modulus in the energy terms to scale from: give the penalty "
                                     "(force/length^3)")
            smoothing = spec["smoothing"]
            position = ufl.as_vector([self.value(v) for v in spec["position"]])
            drive = None
            if spec["force"] is not None:      # moved along its direction until it presses with this force
                force = spec["force"]
                drive = ForceDrive(lambda t, force=force: self.expr.number(force, t), compat.constant(self.mesh, 0.0))
                position = position + drive.shift * ufl.as_vector(Tool.direction_of(spec))
            history, regularisation, friction = None, 0.0, 0.0
            if spec["friction"] > 0.0:
                x_n, t_n = p.slip_history()
                history = (x_n, ufl.as_vector([self.expr.ufl(v, p.xi, t_n, self.parameters) for v in spec["position"]]))
                regularisation = (SLIP_REGULARISATION * h if spec["slip_regularisation"] == "auto"
                                  else spec["slip_regularisation"])
                friction = compat.constant(self.mesh, spec["friction"])
            tool = Tool.from_scene(spec, self.kin.current.x, position, compat.constant(self.mesh, penalty), smoothing,
                                   history, friction, compat.constant(self.mesh, regularisation))
            tool.drive = drive
            p.add_tool(tool)
            settings[spec["name"]] = {"penalty": penalty, "smoothing": smoothing, "cell_size": h,
                                      "friction": spec["friction"], "slip_regularisation": regularisation}
        return settings

    def _quantity(self, name):
        kin = self.kin
        if name in ("H", "kappa"):
            return getattr(kin.current, name)
        if name in ("J", "I1"):
            return getattr(kin, name)
        if name == "shear_angle":
            return kin.shear_angle(0, 1)
        q, fam = name[:-1].split("[")
        f = kin.fibres[self.family_index[fam]]
        return {"lambda": f.lam, "kappa_n": f.kappa_n, "kappa_g": f.kappa_g, "tau_g": f.tau_g}[q]

    # -- running ---------------------------------------------------------------------
    def run(self, on_step=None):
        """Compile, walk the load path (or integrate in time, with ``[dynamics]``),
        compute the ``[modes]``; returns the result dictionary (``status`` ok/failed).

        ``on_step(t)``, if given, is called after every converged step (for
        quantities a scene's outputs cannot name, e.g. in a study script)."""
        p, s, dyn, spec = self.problem, self.scene["solver"], self.scene["dynamics"], self.scene["modes"]
        total = time.perf_counter()
        self.log(f"{self.scene['title']}: {p.num_dofs} dofs, degree {p.degree}, {self.comm.size} rank(s); "
                 f"effects: {', '.join(e.name for e in p.effects)}"
                 + (f"; zero stiffness, not built: {', '.join(self.skipped)}" if self.skipped else "")
                 + "".join(f"; tool {n}: penalty {v['penalty']:.3g}, smoothing {v['smoothing']:.3g}"
                           for n, v in self.tool_settings.items()))
        # the mass form only where a scene asks for inertia (relaxation: a fictitious one)
        relax = s.get("relaxation")
        rho0 = (dyn or spec or {}).get("rho0") if (dyn or spec and spec["count"]) else None
        rho0 = 1.0 if rho0 is None and relax else rho0
        mass = [("mass", compat.expand(modes.mass_form(p, self.value(rho0))))] if rho0 is not None else []
        compiled = p.compile(extra=self.outputs.jit_forms() + mass)
        self.outputs.attach(compiled)
        self.mass = modes.MassMatrix(p, compiled["mass"]) if mass else None
        t = p.timings
        self.log(f"  JIT {t.jit:.1f} s: cache fill {t.jit_fill:.1f} s ({len(t.jit_compiled)} form(s) compiled"
                 f"{' on ' + str(self.comm.size) + ' ranks' if self.comm.size > 1 else ''}), load {t.jit_load:.1f} s; "
                 "per form: " + ", ".join(f"{k} {v:.1f} s" for k, v in t.jit_per_form.items()))
        reference = compat.petsc_vector(p.state).copy()
        result_modes = {}
        if spec and spec["count"] and spec["about"] == "reference":
            result_modes["modes"] = self._vibration_modes(spec)
        if dyn:
            self._set_initial_state(dyn)
        self.series = {"t": [0.0]}
        for name, v in self.outputs.evaluate().items():
            self.series[name] = [v]
        if dyn:
            stepper_class, scheme = ((EnergyConserving, {}) if dyn["scheme"] == "energy_conserving"
                                     else (TimeStepper, {"rho_inf": dyn["rho_inf"]}))
            stepper = stepper_class(
                p, self.mass, dyn["dt"], dyn["t_end"], damping=(dyn["damping"]["mass"], dyn["damping"]["stiffness"]),
                max_cuts=dyn["max_cuts"], options=s["options"], log=self.log, linear_solver=s["linear_solver"],
                velocity=self._initial_velocity(dyn), **scheme)
            self._snapshot(0.0)
        elif relax:
            stepper = Relaxation(p, self.mass, steps=relax["steps"], ramp_periods=relax["ramp_periods"],
                                 damping_ratio=relax["damping_ratio"], hold=relax["hold"], rest=relax["rest"],
                                 rho_inf=relax["rho_inf"], max_cuts=s["max_cuts"], options=s["options"],
                                 log=self.log, linear_solver=s["linear_solver"])
        else:
            stepper = LoadStepper(p, steps=s["steps"], max_cuts=s["max_cuts"], options=s["options"], log=self.log,
                                  linear_solver=s["linear_solver"], linear=s["linear"])

        p.keep_history(0.0)         # friction: the slip counts from the initial state

        def record(t):
            self.series["t"].append(t)
            for name, v in self.outputs.evaluate().items():      # friction still sees this step's slip
                self.series[name].append(v)
            p.keep_history(t)
            if dyn and len(self.series["t"]) % dyn["vtk_every"] == 1 % dyn["vtk_every"]:
                self._snapshot(t)
            if on_step is not None:
                on_step(t)

        status, message, warnings, inertia, energies = "ok", "", [], None, None
        try:
            walked = stepper.run(on_step=record)
            energies = walked if dyn or relax else None        # a load path returns its steps
        except StepFailed as e:
            status, message = "failed", str(e)
            energies = getattr(stepper, "energies", None)      # a motion's series up to its last step
            self.log(f"  FAILED: {e}")
        finally:
            history = stepper.history
            stepper.close()
        if status == "ok" and s["stability_check"] and not dyn:
            inertia = p.stability()
            self.log(f"  stability: {inertia.verdict} ({inertia.negative} negative, {inertia.zero} zero "
                     f"eigenvalue(s) of the tangent; {inertia.expected_negative} negative expected from "
                     f"the constraints; {inertia.seconds:.1f} s)")
            if inertia.warning():
                warnings.append(inertia.warning())
                self.log(f"  WARNING: {inertia.warning()}")
        if status == "ok" and spec:
            if spec["count"] and spec["about"] == "final":
                result_modes["modes"] = self._vibration_modes(spec)
            if spec["buckling"]:
                result_modes["buckling"] = self._buckling_modes(spec, reference)
        reference.destroy()
        t = p.timings
        return {
            "status": status, "message": message, "warnings": warnings,
            "stability": inertia.as_dict() if inertia else None,
            "scene": self.scene.data, "scene_file": str(self.scene.path),
            "dofs": p.num_dofs, "ranks": self.comm.size,
            "effects": [e.name for e in p.effects], "effects_not_built": self.skipped,
            "outputs": {k: v[-1] for k, v in self.series.items() if k != "t"},
            "series": self.series, "energies": energies, **result_modes, "steps": history,
            "tools": self.outputs.tool_report(self.tool_settings),
            "newton_iterations": [h["newton_iterations"] for h in history],
            "step_cuts": sum(h.get("cuts", 0) for h in history),
            "linear_solver": s["linear_solver"],
            "linear_iterations": [h["linear_iterations"] for h in history],
            "timings_s": {"mesh": t.mesh, "jit": t.jit, "jit_cold": t.jit_cold, "jit_warm": t.jit_warm,
                          "jit_fill": t.jit_fill, "jit_load": t.jit_load,
                          "jit_per_form": t.jit_per_form, "jit_compiled_forms": t.jit_compiled,
                          "assembly": t.assembly, "linear_solve": t.solve,
                          "total": time.perf_counter() - total + t.mesh},
            "peak_memory_mib": peak_memory_mib(self.comm),
            "versions": compat.library_versions(),
        }

    # -- dynamics and modes ------------------------------------------------------------
    def _displacement_field(self, components):
        """A state vector whose displacement is the scene's expressions ``components``
        of ``x, y`` (multipliers zero)."""
        u = compat.function(self.problem.W)
        compat.interpolate_displacement(u, self.problem, ufl.as_vector([self.value(c) for c in components]))
        return compat.petsc_vector(u)

    def _set_initial_state(self, dyn):
        p = self.problem
        x = self._displacement_field(dyn["displacement"])
        compat.assign_vector(p.state, x)

    def _initial_velocity(self, dyn):
        return None if all(v == 0.0 for v in dyn["velocity"]) else self._displacement_field(dyn["velocity"])

    def _snapshot(self, t):
        self.snapshots.append((t, self.problem.displacement()))

    def _vibration_modes(self, spec) -> dict:
        found = modes.vibration_modes(self.problem, self.mass, spec["count"], spec["shift"])
        self.log(f"  vibration modes about the {spec['about']} state ({found.seconds:.1f} s): omega = "
                 + ", ".join(f"{w:.6g}" for w in found.omega))
        self.mode_shapes = [self._shape(w) for w in found.vectors]
        return {"about": spec["about"], "omega": found.omega.tolist(),
                "frequency": (found.omega / (2 * math.pi)).tolist(),
                "seconds": found.seconds}

    def _buckling_modes(self, spec, reference) -> dict:
        loaded = compat.petsc_vector(self.problem.state).copy()
        found = modes.buckling_modes(self.problem, reference, loaded, spec["buckling"])
        compat.assign_vector(self.problem.state, loaded)
        loaded.destroy()
        self.log(f"  linearised buckling ({found.seconds:.1f} s): load factors "
                 + ", ".join(f"{v:.6g}" for v in found.values))
        self.buckling_shapes = [self._shape(w) for w in found.vectors]
        return {"load_factor": found.values.tolist(), "seconds": found.seconds}

    def _shape(self, vector):
        """The displacement part of an eigenvector, scaled to a largest |u| of 1."""
        p = self.problem
        state = compat.petsc_vector(p.state).copy()
        compat.assign_vector(p.state, vector)
        shape = p.displacement()
        compat.assign_vector(p.state, state)
        state.destroy()
        vector.destroy()
        compat.normalise(shape, self.comm)
        return shape

    def fields(self):
        """``(vector fields, scalar fields)`` to write: the displacement; per family
        stretch and curvatures; the shear angle; the stress and couple components
        tau^ab, M0^ab, Mbar0_i^ab (per reference area, e:consticomoo)."""
        p, kin = self.problem, self.kin
        scalars = {}
        for name, k in self.family_index.items():
            f = kin.fibres[k]
            scalars.update({f"stretch[{name}]": f.lam, f"kappa_n[{name}]": f.kappa_n,
                            f"kappa_g[{name}]": f.kappa_g, f"tau_g[{name}]": f.tau_g})
        if len(self.family_index) >= 2:
            scalars["shear_angle"] = kin.shear_angle(0, 1)
        tensors = {"tau": sum(e.tau for e in p.effects)}
        couples = [e.M0 for e in p.effects if e.M0 is not None]
        if couples:
            tensors["M0"] = sum(couples)
        for name, k in self.family_index.items():
            in_plane = [e.Mbar0 for e in p.effects if e.Mbar0 is not None and e.fibre is kin.fibres[k]]
            if in_plane:
                tensors[f"Mbar0[{name}]"] = sum(in_plane)
        for label, T in tensors.items():
            base, _, fam = label.partition("[")
            for a, b in ((0, 0), (0, 1), (1, 1)):
                scalars[f"{base}^{a + 1}{b + 1}" + (f"[{fam}" if fam else "")] = T[a, b]
        S = compat.scalar_space(self.mesh, p.degree)
        out = []
        for name, e in scalars.items():
            fn = compat.function(S, name)
            compat.interpolate_expression(fn, e)
            out.append(fn)
        return [p.displacement()], out

    def contact_fields(self) -> list:
        """Per tool the contact pressure (force per current area, >= 0) and the gap
        ``-d`` (length; < 0 where the sheet penetrates), on the displacement's nodes."""
        p, out = self.problem, []
        S = compat.scalar_space(self.mesh, p.degree)
        for tool in p.tools:
            for name, e in ((f"contact_pressure[{tool.name}]", tool.force_density / self.kin.J),
                            (f"gap[{tool.name}]", -tool.penetration)):
                fn = compat.function(S, name)
                compat.interpolate_expression(fn, e)
                out.append(fn)
        return out

    def write_fields(self, directory):
        """:meth:`fields` as VTK Lagrange cells: ``directory/displacement.pvd`` and,
        if there are any, ``directory/fibres.pvd``; with tools ``contact.pvd``
        (:meth:`contact_fields`); a dynamic scene's displacement
        over time ``motion.pvd``; mode shapes ``modes.pvd`` and ``buckling_modes.pvd``
        (the mode number as time).  Collective: every rank calls it."""
        directory = Path(directory)
        vector, scalars = self.fields()
        compat.write_vtk(directory / "displacement.pvd", self.mesh, vector)
        if scalars:
            compat.write_vtk(directory / "fibres.pvd", self.mesh, scalars)
        if self.problem.tools:
            compat.write_vtk(directory / "contact.pvd", self.mesh, self.contact_fields())
        if self.snapshots:
            compat.write_vtk_series(directory / "motion.pvd", self.mesh, [(t, [u]) for t, u in self.snapshots])
        for name, shapes in (("modes", self.mode_shapes), ("buckling_modes", self.buckling_shapes)):
            if shapes:
                compat.write_vtk_series(directory / f"{name}.pvd", self.mesh,
                                        [(k + 1, [u]) for k, u in enumerate(shapes)])


def _time_axis(result) -> str:
    if result["scene"]["solver"].get("relaxation"):
        return "fictitious time tau (load ramped over [0, 1])"
    return "time t" if result["energies"] else "load parameter t"


def plot_load_curves(result, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    series = result["series"]
    names = [k for k in series if k != "t"]
    fig, axes = plt.subplots(1, max(1, len(names)), figsize=(4.2 * max(1, len(names)), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names):
        ax.plot(series["t"], series[name], "o-", ms=3)
        ax.set_xlabel(_time_axis(result))
        ax.set_title(name)
        ax.grid(alpha=0.3)
    fig.suptitle(result["scene"]["title"], fontsize=10)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, path)
    plt.close(fig)


def plot_energies(result, path):
    """The energies of a dynamic run against time, and their balance's drift."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    e = result["energies"]
    fig, (ax, drift) = plt.subplots(1, 2, figsize=(10, 3.8))
    for key, label in (("kinetic", "kinetic T"), ("strain", "strain U"), ("external_work", "external work"),
                       ("support_work", "support work"), ("damping_dissipation", "damping dissipation"),
                       ("total", "T + U - W_ext - W_supports + D")):
        if any(e[key]):
            ax.plot(e["t"], e[key], "-", lw=2 if key == "total" else 1, label=label)
    ax.set_xlabel(_time_axis(result))
    ax.set_ylabel("energy")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    scale = max(abs(v) for v in e["total"]) or 1.0
    drift.plot(e["t"], [(v - e["total"][0]) / scale for v in e["total"]], "k-")
    drift.set_xlabel(_time_axis(result))
    drift.set_ylabel("(E(t) - E(0)) / max |E|")
    drift.grid(alpha=0.3)
    fig.suptitle(result["scene"]["title"], fontsize=10)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, path)
    plt.close(fig)


def run_scene(path, out, comm=MPI.COMM_WORLD, log=None, overrides=None) -> dict:
    """Load (with ``overrides``, see :func:`scene.load`), run and write a scene;
    raises SceneError before anything is written."""
    from .scene import load
    scene = load(path, overrides)
    sim = Simulation(scene, comm, log)
    result = sim.run()
    with postprocess.atomic_directory(out, comm) as staging:
        postprocess.write_json(staging / "result.json", result, comm)
        if comm.rank == 0 and len(result["series"]["t"]) > 1 and len(result["series"]) > 1:
            plot_load_curves(result, staging / "load_curves.png")
        if comm.rank == 0 and result["energies"]:
            plot_energies(result, staging / "energies.png")
        if scene["output"]["vtk"]:
            sim.write_fields(Path(staging) / "fields")
    return result
