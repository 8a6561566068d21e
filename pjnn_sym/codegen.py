"""Stage 'codegen' — the generated folder of a design (docs/guide.md, "The generated folder").

``generate(build)`` is pure: it returns the folder's files as bytes, deterministic for a given
design and CasADi version (no timestamps, absolute paths or random names). ``write(folder,
out)`` writes them atomically.

The C is CasADi's code generator output, with three post-processing steps: CasADi leaves unused
parameters (``iw``, ``w``, ``mem``) in every function, which ``-Wextra -Werror`` rejects, so a
``(void)`` cast of each parameter is inserted at the top of every function body; CasADi's runtime
helpers (``casadi_copy``, ``casadi_ldl``, ...) are made ``static``, so that the object defines no
global symbol but the exported functions; and :func:`~pjnn_sym.single.single_precision` casts
floating literals to ``casadi_real`` and types the math calls, so that ``-Dcasadi_real=float``
computes in single precision throughout. Every output is densified, so each one fills a plain
column-major array of its full shape. The other texts of the folder (the ``Makefile``, the typed
API and demo of :mod:`pjnn_sym.deploy`, the MCU demo of :mod:`pjnn_sym.mcu`) are templates of
``pjnn_sym/templates/`` (:func:`pjnn_sym.render.render`).
"""

from __future__ import annotations

import json
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import __version__, deploy, ledger, mcu
from .aba import METHODS, MODEL_METHODS, forward_dynamics
from .single import single_precision
from .fileio import GENERATOR, write_tree_atomically
from .ledger import DIGITS, LEDGER_FILE
from .controller import outer_lean_gain, settling_velocity
from .dynamics import PARAMETER_UNITS, parameter_names, plant_parameters
from .sde import FRICTION_SPEED, rig_names, rig_vector
from .gains import gains_from_parts
from .stages import Build
from .render import render

_FUNCTION_DEFINITION = re.compile(
    r"^(?P<head>(?:CASADI_SYMBOL_EXPORT |static )?[A-Za-z_][\w \*]*?\b\w+\((?P<params>[^()]*)\)) \{$")
# the definition of one of CasADi's runtime helpers (casadi_copy, casadi_ldl, casadi_qr_solve,
# ...), which CasADi gives external linkage under the design's prefix (<name>_copy, ...): a
# return type (``void``, ``casadi_real``, ``int``, ``const char*`` ...) at the start of a line
_HELPER_DEFINITION = re.compile(r"^(?!(?:static|extern|return|CASADI_SYMBOL_EXPORT)\b)"
                                r"(?=(?:const )?\w+(?:\s*\*+\s*|\s+)casadi_\w+\()", re.M)
# CasADi also emits helpers that nothing in the file calls (casadi_qr_colcomb and
# casadi_qr_singular with a QR solve, casadi_fmax with logsumexp): static and unused, they would
# fail -Wunused-function, hence the attribute
_HELPER_LINKAGE = """/* pjnn_sym: CasADi's runtime helpers are internal to this file */
#if defined(__GNUC__)
#define PJNN_SYM_HELPER static __attribute__((unused))
#else
#define PJNN_SYM_HELPER static
#endif
"""


@dataclass(frozen=True)
class FunctionSpec:
    """One exported function: CasADi name suffix, argument names/expressions, doc, and the
    Function itself where it is not built from the expressions (``function``)."""

    name: str
    inputs: tuple[tuple[str, ca.SX], ...]
    outputs: tuple[tuple[str, ca.SX], ...]
    doc: str
    function: ca.Function | None = None
    method: str = ""


def reference_gains_function(name: str, b: Build) -> ca.Function:
    """``t -> (Kd, Cd, F_eta)`` by linear interpolation of the LQR tables, ``t`` clamped to
    ``[t0, tf]`` (beyond ``tf`` the last values hold); the table the controller reads."""
    n_a = b.lqr.weights.n_a
    table = b.reference.table
    t = ca.MX.sym("t")
    values = table(t)
    k = n_a * n_a
    return ca.Function(f"{name}_reference_gains", [t],
                       [ca.reshape(values[:k], n_a, n_a), ca.reshape(values[k:2 * k], n_a, n_a),
                        values[2 * k:2 * k + n_a]], ["t"], ["Kd", "Cd", "F_eta"])


@dataclass(frozen=True)
class GeneratedFolder:
    """The files of ``generated/<name>/`` (relative path → bytes) and the exported Functions."""

    name: str
    files: dict
    functions: tuple


def function_specs(b: Build) -> tuple[FunctionSpec, ...]:
    """The functions of the generated folder (docs/generated-folder.md, the table of functions)."""
    d = b.dynamics
    ddq, method = forward_dynamics(d, d.q, d.dq, ca.vertcat(d.tau_a, 0))
    model, model_method = b.model, b.model_method
    how = f" ({MODEL_METHODS[model_method]}"
    columns = ", one call per column)" if model_method == "recursive" else ")"
    return (
        FunctionSpec("mass_matrix", (("q", d.q),), (("M", d.M),),
                     "M(q), the mass matrix of (5), n x n" + how + columns, model["mass_matrix"],
                     model_method),
        FunctionSpec("coriolis", (("q", d.q), ("dq", d.dq)), (("C", d.C),),
                     "C(q, dq), Christoffel form, n x n" + how + columns, model["coriolis"],
                     model_method),
        FunctionSpec("gravity", (("q", d.q),), (("g", d.g),), "g(q) of (5), n" + how + ")",
                     model["gravity"], model_method),
        FunctionSpec("forward_dynamics", (("q", d.q), ("dq", d.dq), ("tau_a", d.tau_a)),
                     (("ddq", ddq),), f"noise-free ddq of (5) by the {METHODS[method]}"),
        FunctionSpec("ideal_gains", (("q", d.q), ("dq", d.dq), ("Md", b.gains.M_d),
                                     ("Kd", b.gains.K_d), ("Cd", b.gains.C_d)),
                     (("K", b.gains.K), ("L", b.gains.L), ("T", b.gains.T), ("G", b.gains.G)),
                     "ideal gains K, L, T, G of (26)-(27) for the reference model (Md, Kd, Cd)"),
    )


def casadi_functions(b: Build, specs: tuple[FunctionSpec, ...]) -> tuple[ca.Function, ...]:
    """CasADi Functions named ``<name>_<fn>`` with dense outputs (and the reference tables)."""
    name = b.design.name
    built = {spec.name: spec.function if spec.function is not None else
             ca.Function(f"{name}_{spec.name}", [expr for _, expr in spec.inputs],
                         [ca.cse(ca.densify(expr)) for _, expr in spec.outputs],
                         [arg for arg, _ in spec.inputs], [out for out, _ in spec.outputs])
             for spec in specs if spec.name != "ideal_gains"}
    if any(spec.name == "ideal_gains" for spec in specs):
        # (26)-(27) on the outputs of the generated mass_matrix, coriolis and gravity (shared C)
        n, n_a = b.dynamics.n, b.dynamics.n - 1
        q, dq = ca.MX.sym("q", n), ca.MX.sym("dq", n)
        Md, Kd, Cd = (ca.MX.sym(label, n_a, n_a) for label in ("Md", "Kd", "Cd"))
        outputs = gains_from_parts(n_a)(built["mass_matrix"](q), built["coriolis"](q, dq),
                                        built["gravity"](q), Md, Kd, Cd)
        built["ideal_gains"] = ca.Function(f"{name}_ideal_gains", [q, dq, Md, Kd, Cd],
                                           list(outputs), ["q", "dq", "Md", "Kd", "Cd"],
                                           ["K", "L", "T", "G"])
    functions = tuple(built[spec.name] for spec in specs)
    if b.reference is not None:
        functions += (reference_gains_function(name, b),)
    if b.control is not None:
        functions += (b.controller.init, b.controller.start, b.controller.step, b.plant_step,
                      b.plant_step_p)
    if b.control is not None and b.estimator is not None:
        functions += (b.estimator.step,)
    return functions


def _signature(fn: ca.Function) -> dict:
    return {"inputs": [{"name": fn.name_in(i), "shape": list(fn.size_in(i))}
                       for i in range(fn.n_in())],
            "outputs": [{"name": fn.name_out(i), "shape": list(fn.size_out(i))}
                        for i in range(fn.n_out())]}


def _recorded(b: Build, name: str, compute) -> list:
    """The build's recorded array ``name`` (what its C holds), else ``compute()``, as a list."""
    return np.asarray(b.numbers[name] if name in b.numbers else compute()).tolist()


def plan_csv(b: Build) -> str:
    """``t``, the planned positions ``q_<joint>`` and velocities ``dq_<joint>`` (rounded)."""
    names = b.design.robot.joint_names[:-1]
    header = ["t"] + [f"q_{n}" for n in names] + [f"dq_{n}" for n in names]
    data = b.reference.plan_table
    lines = [",".join(header)] + [",".join(f"{v:.{DIGITS}g}" for v in row) for row in data]
    return "\n".join(lines) + "\n"


def _silence_unused_parameters(source: str) -> str:
    lines = []
    for line in source.splitlines():
        lines.append(line)
        match = _FUNCTION_DEFINITION.match(line)
        if match:
            params = [p.strip() for p in match.group("params").split(",")]
            names = [re.findall(r"\w+", p)[-1] for p in params if p and p != "void"]
            if names:
                lines.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(lines) + "\n"


def _internal_helpers(source: str) -> str:
    """CasADi's runtime helpers made ``static``: the object then defines no global symbol but
    the exported functions and their entry points, and the compiler may drop a helper's
    out-of-line copy once it is inlined (for a planar 8-link chain, 2.3 % fewer instructions
    executed by gcc at ``-O2``: benchmarks/COMPILE_PROFILE.md)."""
    first = _HELPER_DEFINITION.search(source)
    if first is None:
        return source
    head, helpers = source[:first.start()], source[first.start():]
    return head + _HELPER_LINKAGE + _HELPER_DEFINITION.sub("PJNN_SYM_HELPER ", helpers)


def emit_c(name: str, functions: tuple[ca.Function, ...], banner: str, single: bool = True
           ) -> tuple[str, str]:
    """CasADi C source and header for ``functions``, post-processed for ``-Wextra``, with the
    runtime helpers ``static``, and (unless ``single=False``, which tests use to compare with
    CasADi's own C) for single precision."""
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": True, "verbose": True})
    for fn in functions:
        generator.add(fn)
    with tempfile.TemporaryDirectory() as scratch:
        generator.generate(scratch + "/")
        source = Path(scratch, f"{name}.c").read_text()
        header = Path(scratch, f"{name}.h").read_text()
    # single_precision: literals cast to casadi_real and math calls typed, so that the float
    # build has no double operation (the double build compiles to the same object code)
    source = _internal_helpers(_silence_unused_parameters(source))
    return banner + (single_precision(source) if single else source), banner + header


def manifest(b: Build, specs: tuple[FunctionSpec, ...], functions: tuple[ca.Function, ...]
             ) -> dict:
    """The design's parameters, dimensions and every function's signature (JSON-ready)."""
    d, design = b.dynamics, b.design
    n = d.n
    docs = {f"{design.name}_{spec.name}": spec.doc for spec in specs}
    docs[f"{design.name}_reference_gains"] = ("Kd, Cd, F_eta of (22) at time t: the tabulated "
                                              "finite-horizon LQR, then its continuation")
    docs[f"{design.name}_controller_init"] = ("the controller state xc before a start (layout: "
                                              "xc_layout); step from controller_start instead")
    docs[f"{design.name}_controller_start"] = (
        "the controller state xc a run starts from at its first measurement x = [q; dq]: the "
        "reference model and the generator at the measured actuated joints (a bumpless start)")
    docs[f"{design.name}_controller_step"] = (
        "one control period dt: reference model (13), generator (47)/(50), HONN control (32) "
        "with the laws (36) and the robust term (37); returns xc_next and tau_a")
    docs[f"{design.name}_plant_step"] = ("one Euler-Maruyama step of dt of the nominal robot "
                                         "with the design's noise gains; dW ~ N(0, dt I)")
    docs[f"{design.name}_plant_step_p"] = (
        "plant_step of the robot whose physical parameters are p, on a rig with the joint "
        "friction and step scale that follow them in p (layout: plant_parameters): a "
        "mis-modelled plant for Monte Carlo campaigns; without friction and with step scale 1 "
        "it is plant_step of that robot to rounding")
    docs[f"{design.name}_estimator_step"] = (
        "the velocity estimator of ctrl_step_q: encoder positions q -> x_hat = [q_hat; dq_hat] "
        "(backward difference through a first-order low-pass, see 'sensing'); e starts at 0")
    data = {
        "generator": {"name": GENERATOR, "version": __version__, "casadi": ca.__version__},
        "name": design.name,
        "description": design.description,
        "conventions": {
            "state": "x = [q; dq], SI units, angles in rad",
            "joint_order": "actuated joints first, the passive joint last",
            "storage": "every matrix argument is dense and column-major (CasADi)",
            "calling_convention": "CasADi: int f(const casadi_real** arg, casadi_real** res, "
                                  "casadi_int* iw, casadi_real* w, int mem)",
        },
        "dimensions": {"n": n, "n_actuated": n - 1, "n_state": 2 * n},
        "joints": list(b.design.robot.joint_names),
        "robot": b.design.robot.as_dict(),
        "limits": dict(b.design.limits.as_dict(), effort_units=[
            "N m" if link.is_revolute else "N" for link in b.design.robot.links[:-1]],
            effort_rule="controller_step clips tau_a to +-effort; the weight laws hold while "
                        "an actuator saturates"),
        # residuals vary in their last bits between BLAS builds; the manifest records the
        # bounds that were checked (the design script prints the measured values)
        "verification": {
            "dynamics_tolerances": b.properties.tolerances,
            "partition_tolerance": b.partition_report.tolerance,
            "samples": {"dynamics": b.properties.samples, "partition": b.partition_report.samples},
        },
        "functions": {fn.name(): dict(doc=docs.get(fn.name(), ""), **_signature(fn))
                      for fn in functions},
        "codegen": {"model": design.codegen.model,
                    "model_functions": next(spec.method for spec in specs
                                            if spec.name == "mass_matrix")},
    }
    if b.control is not None:
        data["limits"]["plausible"] = b.bounds.as_dict()
    if b.reference is not None:
        w = b.lqr.weights
        data["lqr"] = {"Q": w.Q.tolist(), "Md": w.M_d.tolist(), "Qf": w.Qf.tolist(),
                       "t0": w.t0, "tf": w.tf, "step": b.design.reference.step,
                       "interpolation": "linear in t, clamped to [t0, tf]",
                       "table_digits": DIGITS}
        target = b.design.reference.target
        data["plan"] = {"q_bd": target.text, "k1": target.k1, "k2": target.k2,
                        "q0": b.plan.q0.tolist(),
                        "dq0": [float(f"{v:.12g}") for v in b.plan.dq0],
                        "dq0_chosen": [v is None for v in b.design.reference.dq0],
                        "file": "plan.csv", "v_star": "minimum-norm solution of (46)"}
        if target.posture is not None:
            data["plan"]["posture"] = target.posture.as_dict()
            data["plan"]["v_star"] = "solution of (46) with the posture in the null space of M_ba"
    if b.control is not None:
        data["controller"] = controller_manifest(b)
        robot = b.design.robot
        units = ["N s/m" if not link.is_revolute else "N m s/rad" for link in robot.links] + \
            ["N" if not link.is_revolute else "N m" for link in robot.links] + ["1"]
        data["plant_parameters"] = {
            "names": list(parameter_names(robot)) + list(rig_names(robot)),
            "units": [unit for _ in robot.links for unit in PARAMETER_UNITS] + units,
            "nominal": plant_parameters(robot).tolist() + rig_vector(
                [link.damping for link in robot.links],
                [link.friction for link in robot.links]).tolist(),
            "layout": "per link in joint order: mass, com[0..2] (link frame), inertia[xx, yy, "
                      "zz, xy, xz, yz] (about the centre of mass, link frame), origin_xyz[0..2] "
                      "(the joint's origin in the parent link's frame); then the rig: viscous "
                      "and Coulomb friction per joint (b dq + tau_c tanh(dq / "
                      f"{FRICTION_SPEED:g})) and the step scale (the period is dt times it)",
            "function": f"{design.name}_plant_step_p"}
    if b.control is not None and b.estimator is not None:
        est = b.estimator
        data["sensing"] = {
            "resolution": list(est.sensing.resolution),
            "resolution_units": ["rad" if link.is_revolute else "m"
                                 for link in b.design.robot.links],
            "velocity": "backward difference of q_hat through a first-order low-pass, "
                        "dq_hat += alpha (difference - dq_hat), alpha = 1 - exp(-2 pi f_c dt)",
            "cutoff_hz": est.sensing.cutoff, "cutoff_rule": est.rule,
            "velocity_noise_rms": [float(f"{v:.3g}") for v in est.velocity_noise],
            "estimator_state": est.ne,
            "step": "ctrl_step_q(c, q, k, tau_a): positions only; the estimator's state lives "
                    "in the ctrl struct"}
    return data


def controller_manifest(b: Build) -> dict:
    """dt, noise gains, the HONN configuration, the layout of ``xc`` and the time range."""
    c, weights = b.controller, b.lqr.weights
    cfg = c.config
    a_max = c.a_max
    fits = {key: {"holdout_relative_rms": float(f"{fit.relative():.3g}"), "samples": fit.samples}
            for key, fit in c.fits.items()}
    return {
        "dt": cfg.dt,
        "time": dict(
            t0=weights.t0, **b.reference.continuation.as_dict(),
            note="ctrl_step takes the tick k (t = t0 + k dt): up to t_switch the finite-horizon "
                 "tables, past it their continuation (periodic: steady-state gains and the "
                 "periodic costate at (t - t_switch) mod period; hold: the values at t_switch); "
                 "it runs for as long as it is called"),
        "noise": {"gains": list(cfg.noise), "units": "N/sqrt(s) (prismatic), N m/sqrt(s) "
                  "(revolute)", "model": "M dq' = (tau - C dq - g) dt + diag(noise) dW"},
        "honn": {"gains_basis": c.basis.as_dict() if c.basis else None,
                 "generator_basis": c.basis_v.as_dict() if c.basis_v else None,
                 "neuron": "prod_j tanh(z_j / scale_j)^d_j, total degree <= order",
                 "init": cfg.init, "fits": fits,
                 "fit_region": {kind: {k: list(v) for k, v in box.items()}
                                for kind, box in c.region.items()}},
        "adaptation": {"gamma": dict(cfg.gamma), "sigma": cfg.sigma, "sigma_v": cfg.sigma_v,
                       "law": cfg.law, "regressors": cfg.regressors,
                       "regressors_rule": "state: K q_bar_a + T r_m (the paper's (32)); deviation: "
                                          "K [q_a - q_m; dq_a] + T (r_m - K_d q_m)",
                       "leak": "sigma-modification toward the initial weights",
                       "projection": {"radius": cfg.radius, "radius_floor": cfg.radius_floor,
                                      "rule": "|W - W0| <= radius * max(|W0|, radius_floor) "
                                              "per block, radial projection each period"}},
        "robust": {"form": cfg.robust, "k_r": cfg.k_r, "k2": cfg.k2, "k3": c.k3,
                   "boundary": cfg.boundary, "m_bar": float(f"{c.m_bar:.6g}")},
        "P_m": c.P_m.tolist(), "P_W": c.P_W.tolist(), "Q_m": np.asarray(cfg.Q_m).tolist(),
        "Q_W": np.asarray(cfg.Q_W).tolist(),
        "coupling_sign": c.coupling_sign.tolist(),
        "outer_loop": None if cfg.outer_loop is None else dict(
            cfg.outer_loop, lean_gain=_recorded(  # the build's numbers, as in the C
                b, "controller.lean_gain", lambda: outer_lean_gain(b.partition, b.plan.q0)),
            settling_velocity=_recorded(b, "controller.settling_velocity", lambda: (
                settling_velocity(b.partition, b.plan.q0, b.design.reference.target))),
            rule="q_bd += clip(lean_gain . (-omega^2 (q_a - q_ad_plan) - 2 zeta omega dv), "
                 "+-max_lean); dv = dq_a - dq_ad_plan, plus settling_velocity . [q_b - q_bd; "
                 "dq_b - dq_bd] when predict; then within the rail supervisor's bounds",
            rail=None if c.rail is None else c.rail.as_dict(b.design.robot.joint_names)),
        "accel_limit": None if a_max is None else {
            "v_max": [float(f"{v:.12g}") for v in a_max],
            "rule": "the generator's acceleration v_hat is clipped to +-v_max (auto: tau_max_i / "
                    "M_a,ii at the plan's start)"},
        "nxc": c.nxc,
        "xc_layout": [blk.as_dict() for blk in c.layout],
        "weights_storage": "W[(i*cols + j)*l + k] for gain entry (i, j) and neuron k",
        "integration": "weights: explicit Euler; q_m, q_ad, q_bm: exact for the acceleration "
                       "held over the period; inputs (x, t) held over the period",
    }


def makefile(name: str, controller: bool = False) -> str:
    """A Makefile honouring CC, CFLAGS, LDFLAGS: ``all`` builds ``lib<name>.a``, ``lib<name>.so``
    (and, with a controller, the typed API and the demo ``<name>_demo``); ``check`` runs the demo
    (nonzero exit if the passive joint falls or a value turns non-finite); ``clean``."""
    if controller:
        return render("Makefile", NAME=name, OBJECTS=f"{name}.o {name}_api.o",
                      DEMO=f" {name}_demo", CHECK=render("make/demo.mk"))
    return render("Makefile", NAME=name, OBJECTS=f"{name}.o", DEMO="",
                  CHECK=render("make/library.mk"))


def _json_bytes(data: dict) -> bytes:
    return (json.dumps(data, indent=2, sort_keys=True, ensure_ascii=False) + "\n").encode()


def generate(b: Build, certificate: dict | None = None) -> GeneratedFolder:
    """All files of the generated folder of ``b.design`` (pure and deterministic).

    ``certificate`` (:meth:`pjnn_sym.certify.Certificate.as_dict`) goes into the manifest; one
    that did not pass also marks the API header, whose build then needs
    ``<NAME>_ACCEPT_UNCERTIFIED``. The C of ``<name>.c`` does not depend on it (what was
    certified is what is written)."""
    name = b.design.name
    specs = function_specs(b)
    functions = casadi_functions(b, specs)
    banner = (f"/* Generated by pjnn_sym {__version__} with CasADi {ca.__version__} for design "
              f"'{name}'. Do not edit: regenerate with the design script. */\n")
    source, header = emit_c(name, functions, banner)
    files = {
        f"{name}.c": source.encode(),
        f"{name}.h": header.encode(),
        "Makefile": makefile(name, b.control is not None).encode(),
        "manifest.json": _json_bytes(dict(manifest(b, specs, functions), **(
            {"certificate": certificate} if certificate is not None else {}))),
    }
    if b.reference is not None:
        files["plan.csv"] = plan_csv(b).encode()
    if b.numbers:  # the record a regeneration keeps its numbers by (pjnn_sym.ledger)
        files[LEDGER_FILE] = ledger.Ledger(entries=b.numbers).dump()
    if b.control is not None:
        files[f"{name}_api.h"] = (banner + deploy.api_header(b, certificate)).encode()
        files[f"{name}_api.c"] = (banner + deploy.api_source(b)).encode()
        files[f"{name}_demo.c"] = (banner + deploy.demo_source(b)).encode()
        files["CMakeLists.txt"] = deploy.cmakelists(name).encode()
        partial = GeneratedFolder(name, files, functions)
        files.update({f"mcu/{path}": data for path, data in mcu.mcu_files(partial).items()})
    return GeneratedFolder(name, files, functions)


STUDY_OUTPUTS = ("report.md", "plots")  # written by `pjnn-sym simulate`, kept on regeneration
DEMO_PLOT = "plots/c_demo.png"  # written by `pjnn-sym plot-demo`, kept on regeneration


def write(folder: GeneratedFolder, out: str | Path) -> Path:
    """Write ``folder`` to ``out`` atomically (all files or none), recorded in its
    ``SHA256SUMS`` (:func:`~pjnn_sym.fileio.write_tree_atomically`).

    The study's outputs of an earlier run (the files of :data:`STUDY_OUTPUTS` that the old
    folder's record lists, when ``folder`` writes nothing there) and the demo's plot
    :data:`DEMO_PLOT` are kept when the design is unchanged (the same ``manifest.json``,
    compared under the writers' lock), and dropped with the old folder otherwise: a report
    never outlives the design it was made for. Call :func:`~pjnn_sym.fileio.prepare_target`
    on ``out`` before building, to refuse an unusable ``--out`` at once.
    """
    return write_tree_atomically(out, folder.files, keep=STUDY_OUTPUTS + (DEMO_PLOT,),
                                 keep_if_same="manifest.json")
