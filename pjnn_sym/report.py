"""Readable text of the derived model: symbolic (common subexpressions named) and numeric."""

from __future__ import annotations

from dataclasses import dataclass

import hashlib
import re
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import VerificationError
from .partition import BLOCK_NAMES
from .continuation import CLOSURE_TOLERANCE, periodic_costate_check
from .plan import rig_start
from .stages import Build

_STRUCTURAL_ZERO = re.compile(r"(?<![\w.])00(?![\w.])")  # CasADi prints structural zeros as 00

_DISPLAY = {
    "M": ("M", "mass matrix, (5)"), "C": ("C", "Coriolis, Christoffel form, (5)"),
    "g": ("g", "gravity, (5)"),
    "M_a": ("M_a", "(4)"), "M_ab": ("M_ab", "(4)"), "M_ba": ("M_ba", "(4)"), "M_b": ("M_b", "(4)"),
    "C_a": ("C_a", "(4)"), "C_ab": ("C_ab", "(4)"), "C_ba": ("C_ba", "(4)"), "C_b": ("C_b", "(4)"),
    "g_a": ("g_a", "(4)"), "g_b": ("g_b", "(4)"),
    "S_a": ("S_a", "Schur complement of M_a, (6)"), "S_b": ("S_b", "Schur complement of M_b, (6)"),
    "calM": ("𝓜", "= S_b, (8)"), "calS": ("𝓢", "= S_b I0 M⁻¹ = [I, -M_ab/M_b], (8)"),
    "calC_a": ("𝓒_a", "(8)"), "calC_b": ("𝓒_b", "(8)"), "calG": ("𝓖", "= 𝓢 g, (8)"),
    "A_a": ("A_a", "(12)"), "A_b": ("A_b", "(12)"), "B": ("B", "(12)"),
}


def _split_definitions(text: str) -> tuple[list[str], str]:
    """Split CasADi's ``@1=expr, @2=expr, body`` printing into definitions and body."""
    definitions = []
    text = text.strip()
    while text.startswith("@"):
        depth = 0
        for i, char in enumerate(text):
            if char in "([":
                depth += 1
            elif char in ")]":
                depth -= 1
            elif char == "," and depth == 0:
                definitions.append(text[:i].strip())
                text = text[i + 1:].strip()
                break
        else:
            break
    return definitions, text


_NUMBER = re.compile(r"^-?\d+(\.\d*)?(e[-+]?\d+)?$")


def _inline_constants(definitions: list[str], body: str) -> tuple[list[str], str]:
    """Put back subexpressions that are bare numbers (CasADi names repeated constants too)."""
    kept, numbers = [], []
    for definition in definitions:
        for token, value in numbers:  # a later definition may use an inlined number
            definition = token.sub(value, definition)
        name, _, value = definition.partition("=")
        if _NUMBER.match(value.strip()):
            token = re.compile(re.escape(name.strip()) + r"(?!\d)")
            numbers.append((token, value.strip()))
            body = token.sub(value.strip(), body)
            kept = [token.sub(value.strip(), d) for d in kept]
        else:
            kept.append(definition)
    return kept, body


def format_symbolic(label: str, note: str, expr: ca.SX) -> str:
    """One matrix as text: its named common subexpressions, then the matrix."""
    definitions, body = _inline_constants(*_split_definitions(str(ca.cse(expr))))
    lines = [f"{label}  [{note}]  ({expr.size1()}x{expr.size2()})"]
    lines += [f"    {line}" for line in _STRUCTURAL_ZERO.sub("0", body).splitlines()]
    if definitions:
        lines.append("  where " + definitions[0].replace("=", " = ", 1))
        lines += ["        " + d.replace("=", " = ", 1) for d in definitions[1:]]
    return "\n".join(lines)


def format_numeric(label: str, value: np.ndarray) -> str:
    text = np.array2string(np.atleast_2d(value), precision=6, suppress_small=True,
                           max_line_width=100)
    return f"{label} =\n" + "\n".join("    " + row for row in text.splitlines())


def model_summary(b: Build, q: np.ndarray | None = None, dq: np.ndarray | None = None) -> str:
    """The derived model and subsystem matrices, symbolically and (optionally) at ``(q, dq)``."""
    d, part = b.dynamics, b.partition
    robot = b.design.robot
    out = [f"design {b.design.name!r}: {b.design.description}".rstrip(": "),
           f"  joints q = [{', '.join(robot.joint_names)}] "
           f"({', '.join(link.joint for link in robot.links)}); passive: {robot.joint_names[-1]}"]
    symbolic = {"M": d.M, "C": d.C, "g": d.g}
    symbolic.update({k: getattr(part, k) for k in BLOCK_NAMES})
    out.append("\n-- symbolic model --")
    for key, expr in symbolic.items():
        label, note = _DISPLAY[key]
        out.append(format_symbolic(label, note, expr))
    gains = b.gains
    out.append("\n-- ideal gains (26)-(27), in the reference model's Md, Kd, Cd --")
    for label, note, expr in (("K", "(26)", gains.K), ("L", "(27)", gains.L),
                              ("T", "(27)", gains.T), ("G", "(26)", gains.G)):
        out.append(format_symbolic(label, note, expr))
    if q is not None:
        dq = np.zeros(d.n) if dq is None else dq
        out.append(f"\n-- numeric at q = {np.array2string(q, precision=4)}, "
                   f"dq = {np.array2string(dq, precision=4)} --")
        numeric = {"M": np.array(d.function("M")(q)), "C": np.array(d.function("C")(q, dq)),
                   "g": np.array(d.function("g")(q)).T}
        numeric.update(part.evaluate(q, dq))
        for key, value in numeric.items():
            out.append(format_numeric(_DISPLAY[key][0], value))
        if b.reference is not None:
            lqr = b.lqr
            Md, Kd, Cd = lqr.weights.M_d, lqr.K_d[0], lqr.C_d[0]
            out.append(f"ideal gains with the LQR reference model at t = {lqr.t[0]:g} s "
                       f"(Kd = {np.array2string(Kd, precision=4)}, "
                       f"Cd = {np.array2string(Cd, precision=4)}):")
            for label, value in zip("KLTG", gains.function()(q, dq, Md, Kd, Cd)):
                out.append(format_numeric(label, np.array(value)))
    return "\n".join(out)


def _riccati_second_method(lqr) -> float:
    """``P(t0)`` of the table against scipy's DOP853 on the plain Riccati ODE
    ``-Ṗ = AᵀP + PA - P B M_d⁻¹ Bᵀ P + Q̄`` from ``P(t_f) = Q_f`` (rtol 1e-11), relative."""
    from scipy.integrate import solve_ivp

    from .lqr import Q_bar, reference_model

    w = lqr.weights
    A, B = reference_model(w.n_a)
    S, Qb, size = B @ np.linalg.solve(w.M_d, B.T), Q_bar(w.Q), 2 * w.n_a

    def rhs(_t, p):
        P = p.reshape(size, size)
        return -(A.T @ P + P @ A - P @ S @ P + Qb).ravel()

    solution = solve_ivp(rhs, (w.tf, w.t0), np.asarray(w.Qf, dtype=float).ravel(),
                         method="DOP853", rtol=1e-11, atol=1e-12)
    P0 = solution.y[:, -1].reshape(size, size)
    return float(np.max(np.abs(lqr.P[0] - P0)) / np.max(np.abs(P0)))


def require_bounds(rows: list[tuple[str, str, float, str]]) -> None:
    """Raise :class:`~pjnn_sym.errors.VerificationError` if a row with a numeric bound
    (``<= x`` or ``>= x``) is outside it."""
    for stage, check, value, bound in rows:
        match = re.match(r"(<=|>=) ([0-9.e+-]+)", bound)
        if match and not (value <= float(match.group(2)) if match.group(1) == "<="
                          else value >= float(match.group(2))):
            raise VerificationError(f"{stage}: {check} is {value:.3g}, outside its bound {bound}; "
                                    "nothing was written")


def generated_c_row(name: str, files: dict, functions, samples: int = 20, seed: int = 6
                    ) -> tuple[str, str, float, str]:
    """The code-generation row: the generated C (``files[<name>.c]``) compiled with the C
    compiler (``$CC`` or ``cc``) into a shared library, loaded by ``casadi.external`` and
    compared with every exported CasADi Function at ``samples`` seeded inputs (worst relative
    difference). Without a compiler the row says so (measured NaN, not checked)."""
    import os
    import shutil
    import subprocess
    import tempfile

    compiler = os.environ.get("CC", "cc")
    if shutil.which(compiler) is None:
        return ("codegen", "generated C vs the CasADi Functions", float("nan"),
                f"not checked: no C compiler {compiler!r}")
    rng = np.random.default_rng(seed)
    worst = 0.0
    with tempfile.TemporaryDirectory() as scratch:
        source, library = Path(scratch, f"{name}.c"), Path(scratch, f"lib{name}.so")
        source.write_bytes(files[f"{name}.c"])
        subprocess.run([compiler, "-O1", "-fPIC", "-shared", str(source), "-o", str(library),
                        "-lm"], check=True, capture_output=True)
        for fn in functions:
            compiled = ca.external(fn.name(), str(library))
            for _ in range(samples):
                args = [rng.normal(size=fn.size_in(i)) for i in range(fn.n_in())]
                args = [ca.DM(a) for a in args]
                for ours, theirs in zip(compiled.call(args), fn.call(args)):
                    ours, theirs = np.array(ours), np.array(theirs)
                    scale = max(float(np.max(np.abs(theirs))), 1e-300) if theirs.size else 1.0
                    if theirs.size and np.all(np.isfinite(theirs)):
                        worst = max(worst, float(np.max(np.abs(ours - theirs))) / scale)
    return ("codegen", f"generated C vs the CasADi Functions ({len(functions)} functions, "
            f"{samples} seeded inputs each)", worst, "<= 1e-12")


def verification_rows(b: Build) -> list[tuple[str, str, float, str]]:
    """``(stage, check, measured, bound)`` for every check of every stage of ``b``."""
    p, r = b.properties, b.partition_report
    t = p.tolerances
    rows = [("model", *row) for row in (
        ("M symmetric", p.symmetry, f"<= {t['symmetry']:g}"),
        ("M positive definite (min λmin/λmax)", p.definiteness, "> 0"),
        ("Ṁ - 2C skew-symmetric", p.skew, f"<= {t['skew']:g}"),
        ("forward dynamics solve (5)", p.forward_dynamics, f"<= {t['forward_dynamics']:g}"),
        ("energy drift, unforced, 1 s", p.energy_drift, f"<= {t['energy_drift']:g}"),
        ("block inverse (6) vs inv(M)", r.block_inverse, f"<= {r.tolerance:g}"),
        ("𝓢, 𝓒, 𝓖 (8) vs inv(M) formulas", r.calS, f"<= {r.tolerance:g}"),
        ("(9)+(10) reproduce (5)", r.subsystems, f"<= {r.tolerance:g}"),
        ("state space (11) vs (5)", r.state_space, f"<= {r.tolerance:g}"),
        ("ideal gains (26)-(27): (23) into (5) gives (13)", b.matching, "<= 1e-09"),
    )]
    for index in (5, 6, 7, 8):
        rows[index] = ("partition",) + rows[index][1:]
    rows[9] = ("gains",) + rows[9][1:]
    if b.model_method == "recursive":
        rows.append(("codegen", "recursive M, C, g vs the Lagrangian closed forms",
                     b.model_error, "<= 1e-10"))
    if b.reference is not None:
        plan, lqr = b.plan, b.lqr
        after = plan.t >= plan.t[0] + 5.0
        rms = float(np.sqrt(np.mean((plan.q_b[after] - plan.q_bd[after]) ** 2)))
        care_gap = float(np.max(np.abs(lqr.P[0] - lqr.P_inf)) / np.max(np.abs(lqr.P_inf)))
        coupling = float(np.min(np.abs(plan.coupling)) / np.abs(plan.coupling[0]))
        rows += [("plan", "RMS(q_b - q_bd) after 5 s (rad)", rms, "nominal, noise-free"),
                 ("plan", "min |M_b⁻¹ M_ba| / its initial value", coupling, ">= 0.01"),
                 ("LQR", "P(t0): table vs DOP853 on the Riccati ODE", _riccati_second_method(lqr),
                  "<= 1e-08"),
                 ("LQR", "|P(t0) - P_CARE| / |P_CARE|", care_gap, "long-horizon limit")]
        cont = b.reference.continuation
        if cont.kind == "periodic":
            rows += [("continuation", "periodic costate (21) with P∞: monodromy vs 6 periods "
                      "of DOP853, relative", periodic_costate_check(lqr, cont), "<= 1e-08"),
                     ("continuation", "the plan's drift over its last period / its range "
                      "(max of q_ad, dq_ad, v; closed)", max(
                          cont.residual[f"{key}_relative"] for key in ("q_ad", "dq_ad", "v")),
                      f"<= {CLOSURE_TOLERANCE:g}")]
    if b.control is not None:
        c = b.controller
        cfg = c.config
        W = np.array([[0.0, 1.0], [-b.design.reference.target.k1, -b.design.reference.target.k2]])
        for label, A, P, Q in (("(35): A_mᵀP_m + P_m A_m + Q_m", c.A_m, c.P_m, cfg.Q_m),
                               ("Theorem 2: A_WᵀP_W + P_W A_W + Q_W", W, c.P_W, cfg.Q_W)):
            residual = A.T @ P + P @ A + np.asarray(Q)
            rows.append(("controller", f"Lyapunov {label}, relative",
                         float(np.max(np.abs(residual)) / np.max(np.abs(Q))), "<= 1e-06 (P on a "
                         "10-digit grid)"))
        for key, fit in c.fits.items():
            rows.append(("controller", f"HONN fit of the {'ideal gains' if key == 'gains' else 'v*'}"
                         ", held-out RMS / RMS", fit.relative(), f"{fit.samples} points"))
    return rows


def verification_summary(b: Build) -> str:
    """The measured residual of every check, with its bound."""
    rows = verification_rows(b)
    width = max(len(f"{stage}: {name}") for stage, name, _, _ in rows)
    lines = [f"-- verification ({b.properties.samples} seeded states) --"]
    lines += [f"  {stage + ': ' + name:<{width}}  {value:9.2e}  ({bound})"
              for stage, name, value, bound in rows]
    return "\n".join(lines)


RESIDUAL_FLOOR = 1e-9  # rounding-level residuals (all shipped: <= 3e-11) print as "< 1e-09"


def _measured(value: float) -> str:
    """A verification row's measured value in ``report.md``, the same on every machine: two
    significant digits, or ``< RESIDUAL_FLOOR`` for a residual at the level of rounding."""
    return f"< {RESIDUAL_FLOOR:g}" if abs(value) < RESIDUAL_FLOOR else f"{value:.2g}"


def _g(value, digits: int = 3) -> str:
    """A number to ``digits`` significant digits ("—" for None/NaN)."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "—"
    return f"{value:.{digits}g}"


@dataclass(frozen=True)
class Labels:
    """Names and units of a robot's joints for tables, plots and checks: the passive joint's
    name and unit (rad or m), the actuated joints' effort unit (N, N m, or both)."""

    passive: str
    unit: str
    effort: str
    actuated: tuple

    @property
    def rate(self) -> str:
        return f"{self.effort}/s"


def labels(robot) -> Labels:
    """The :class:`Labels` of ``robot``."""
    units = {"N m" if link.is_revolute else "N" for link in robot.links[:-1]}
    return Labels(robot.joint_names[-1], "rad" if robot.links[-1].is_revolute else "m",
                  units.pop() if len(units) == 1 else "N or N m", robot.joint_names[:-1])


def study_table(study) -> str:
    """The study's results as a markdown table, one row per controller."""
    lo, hi = study.scenario.window
    robot = study.plant
    lab = labels(robot)
    travel = ", ".join(f"{link.name} {'rad' if link.is_revolute else 'm'}"
                       for link in robot.links[:-1])
    rows = [f"| controller | paths | fell (first at) | {lab.passive} RMS over "
            f"[{lo:g}, {hi:g}] s, mean (5–95 %) [max], {lab.unit} | peak \\|q_b\\|, "
            f"{lab.unit} | peak \\|τ\\|, {lab.effort} | τ RMS (window, median), {lab.effort} | "
            f"dτ/dt RMS (window, median), {lab.rate} | "
            "e settled (median, 5–95 %), s | e plateau, ‖e‖_Pm | "
            f"travel ({travel}) [paths off limits] |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, metrics in study.metrics.items():
        s = metrics.summary()
        fell = f"{s['fell']}" + (f" ({_g(s['first_fall'])} s)" if s["fell"] else "")
        rms = f"{_g(s['rms_mean'])} ({_g(s['rms_p5'])}–{_g(s['rms_p95'])}) [{_g(s['rms_max'])}]"
        settle = "—"
        plateau = _g(s.get("plateau"))
        if "settled" in s and s["settled"]:
            settle = (f"{s['settled']}/{s['paths'] - s['fell']}: {_g(s['settling_median'])} "
                      f"({_g(s['settling_p5'])}–{_g(s['settling_p95'])})")
            if s["settled"] == s["paths"] - s["fell"] and s["settling_p95"] == s["t0"]:
                settle = "inside throughout"
        span = "—" if "travel_min" not in s else "; ".join(
            f"{lo_:.3g} … {hi_:.3g}" for lo_, hi_ in zip(s["travel_min"], s["travel_max"]))
        if "left_limits" in s:
            span += f" [{s['left_limits']}]"
        rows.append(f"| {study.labels[key]} | {s['paths']} | {fell} | {rms} | "
                    f"{_g(s['peak_angle'])} | {_g(s['peak_force'])} | {_g(s['force_rms'])} | "
                    f"{_g(s['force_rate'])} | {settle} | {plateau} | {span} |")
    return "\n".join(rows)


def learning_table(study) -> str:
    """The learned gains' distance from the true plant's ideal gains (relative RMS over the
    operating region, :mod:`pjnn_sym.learning`), median over the paths, at the start and the
    end of the run, with the reduction factor; one row per adaptive controller."""
    if not study.learning:
        return ""
    blocks = ("K", "L", "T", "G", "v")
    head = " | ".join(f"{label} start → end (÷)" for label in ("K̂", "L̂", "T̂", "Ĝ", "v̂"))
    rows = [f"| controller | {head} |", "|---|" + "---|" * len(blocks)]
    for key, le in study.learning.items():
        cells = []
        for block in blocks:
            median = le.median(block)
            cells.append(f"{_g(median[0])} → {_g(median[-1])} (÷{_g(le.reduction(block))})")
        rows.append(f"| {study.labels[key]} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def study_checks(study, b: Build) -> list[tuple[str, bool, str]]:
    """The design's requirements (name, passed, measured) on the HONN controller's paths: no
    fall, the passive joint's RMS 95th percentile (where required), each actuated joint's peak
    effort against the required peak or the actuator limit, and the travel limits."""
    if "honn" not in study.metrics:
        return []
    metrics = study.metrics["honn"]
    s = metrics.summary()
    lab = labels(b.design.robot)
    req, limits = b.design.requirements, b.design.limits
    stood = s["fell"] == 0
    checks = [(f"no path with |{lab.passive}| >= {study.scenario.fall_angle:g} {lab.unit}",
               stood, f"{s['fell']} fell, peak {_g(s['peak_angle'])} {lab.unit}")]
    if req.rms is not None:
        checks.append((f"{lab.passive} RMS p95 <= {req.rms:g} {lab.unit} (requirements.rms)",
                       stood and s["rms_p95"] <= req.rms, _g(s["rms_p95"])))
    bound = req.effort if req.effort is not None else limits.effort
    if bound is not None:
        what = "requirements.effort" if req.effort is not None else "limits.effort"
        checks.append((f"peak |τ| <= {', '.join(f'{j} {v:g}' for j, v in zip(lab.actuated, bound))}"
                       f" {lab.effort} ({what})", stood and s["peak_force"] <= min(bound) + 1e-9,
                       f"peak {_g(s['peak_force'])} {lab.effort}"))
    if limits.position is not None and "left_limits" in s:
        checks.append(("every path within limits.position", s["left_limits"] == 0,
                       f"{s['left_limits']} of {s['paths']} left"))
    return checks


STUDY_MARKER = "<!-- tracking study:"  # the start of the study section's first line


def toolchain_id() -> str:
    """The first 12 hex digits of the SHA-256 of pjnn_sym's sources: a study written by other
    code (a changed peer, say) is not kept, even for the same manifest."""
    digest = hashlib.sha256()
    here = Path(__file__).resolve().parent
    templates = sorted(p for p in (here / "templates").rglob("*") if p.is_file())
    for path in sorted(here.glob("*.py")) + templates:
        digest.update(path.relative_to(here).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:12]


def study_marker() -> str:
    """The first line of a tracking-study section written by this toolchain."""
    return (f"{STUDY_MARKER} written by pjnn-sym simulate with pjnn_sym sources "
            f"{toolchain_id()}; kept while the design and the sources are unchanged -->")


def supervisor_line(r, names: tuple) -> str:
    """The study report's line on the rail supervisor ``r`` (:class:`pjnn_sym.supervisor.RailGuard`)."""
    return ("- rail supervisor (docs/rail.md): the lean is bounded so that "
            + ", ".join(f"{names[i]} can stop inside [{_g(lo)}, {_g(hi)}] braking at {_g(brake)}"
                        for i, lo, hi, brake in zip(r.joints, r.lo, r.hi, r.brake))
            + f" (a bound on the stopping distance: reaction {_g(r.reaction)} s, band "
              f"{_g(r.band)}, leans up to ±{_g(r.max_lean)})")


def study_report(study, b: Build, command: str, manifest_sha256: str, figures: list) -> str:
    """The tracking-study section of ``report.md`` (numbers to 3 significant digits), starting
    with :func:`study_marker`."""
    sc = study.scenario
    cfg = b.design.controller
    c = b.controller
    mismatch = ", ".join(f"{k} {v * 100:+g} %" for k, v in sc.mismatch) or "none (nominal plant)"
    lines = [
        study_marker(),
        "## Tracking study",
        "",
        f"Written by `{command}` for the design whose `manifest.json` has SHA-256 "
        f"`{manifest_sha256}`.",
        "",
        "### Scenario",
        "",
        f"- plant: the design's robot mis-modelled by {mismatch}",
        f"- noise gains (generalised force, per joint): {', '.join(_g(v) for v in study.noise)} "
        f"(N/√s or N·m/√s), `dW ~ N(0, dt I)`, seeds {sc.first_seed}…"
        f"{sc.first_seed + sc.seeds - 1}, the same noise paths for every controller",
        f"- passive joint ({labels(b.design.robot).passive}) starts at "
        f"{', '.join(_g(v) for v in sc.starts)} {labels(b.design.robot).unit}; "
        f"{sc.seeds} seeds each, {sc.seeds * len(sc.starts)} paths per controller; the "
        f"velocities start at {_vector(rig_start(b.plan, b.design.reference.dq0)[b.dynamics.n:])}"
        " (at rest where the plan chose the velocity); the HONN and model-based controllers "
        "start from that measurement (`ctrl_start`: their reference model and generator at the "
        "measured state), the LQR peer tracks the plan from it; a path counts as off limits "
        "when a joint left limits.position at any time, also after a fall",
        f"- control period dt = {_g(cfg.dt)} s, horizon {_g(sc.t_end)} s, evaluation window "
        f"[{sc.window[0]:g}, {sc.window[1]:g}] s, target q_bd = `{b.design.reference.target.text}`",
        "- what the controllers see: "
        + (f"{sc.sensing.describe()} (the matching error e and its settling are the "
           "controller's own, from what it sees; the passive joint's RMS is the plant's)"
           if sc.sensing is not None else "the exact state"),
        f"- matching-error settling band ‖e‖_Pm ≤ {_g(sc.band)}: the controller starts at the "
        "measurement (e(0) = 0); the mis-modelling and the passive start push e up in the first "
        "seconds, and the settling time is when it re-enters the band for good. e does not "
        "return to 0: the mismatch leaves a plateau the laws do not remove (the table's "
        "plateau: the median ‖e‖_Pm over the second half of the window) and the noise enters "
        "(34) directly",
        "",
        "### Results",
        "",
        study_table(study),
        "",
    ]
    if study.learning:
        le = next(iter(study.learning.values()))
        lines += [
            "### What the adaptation learns",
            "",
            "Distance of the learned networks from the ideal gains (26)–(27) and v* (46) of the "
            "true (mis-modelled) plant: the relative RMS error over "
            f"{le.samples} points of the operating region (1 = as far as zero weights, 0 = "
            "learned), median over the paths that stayed up, at the start and at the end of the "
            "run, and the "
            "factor by which it fell:",
            "",
            learning_table(study),
            "",
        ]
    lines += [
        f"### Requirements (HONN controller, {'fitted' if cfg.init == 'fit' else 'zero'} "
        "initial weights, on this study's paths)",
        "",
    ]
    for name, passed, measured in study_checks(study, b):
        lines.append(f"- {'PASS' if passed else 'FAIL'}: {name} (measured {measured})")
    lemma = study.lemma1
    if lemma:
        measured = lemma["measured"]
        if not np.isfinite(measured):
            verdict = "that path never settled into the band"
        elif measured > lemma["bound"]:
            verdict = (f"the measured time is {measured / lemma['bound']:.3g}× the bound, so the "
                       "bound does not hold here")
        else:
            verdict = "the measured time is within the bound"
        lines += [
            "",
            "### Lemma 1",
            "",
            f"From the largest matching error of the HONN paths that stayed up (‖e‖_Pm = "
            f"{_g(lemma['peak'])} at t = {_g(lemma['t_peak'])} s, path {lemma['path']}), Lemma 1 "
            f"with (42) (γ = 3/4, V = U_1, c = k_0 (2 m̄/‖P_m‖²)^(3/4), k_0 = 2 k_1 ‖P_m‖², "
            f"k_1 = k_r = {_g(cfg.k_r)}, m̄ = {_g(c.m_bar)}) bounds the expected time to e = 0 by "
            f"{_g(lemma['bound'])} s; measured from the peak into the band: "
            f"{_g(measured)} s: {verdict}.",
            "",
            "It cannot be expected to hold, for reasons of structure rather than tuning: the "
            "proof's (41) needs `sgn` (the default `sat` is linear inside its boundary layer) and "
            "k_r ≥ k_1 + k_r1 + k_r2 with k_r1, k_r2 bounding the networks' errors, which cannot "
            "be checked on a plant; the Itô term of U_1 is O(‖e‖²) while -k_0‖e‖³ vanishes "
            "faster near 0; and Bᵀ P_m e = 0 does not imply e = 0. In this run the cubic part of "
            f"(37), k_r eᵀP_m e + k_3 (‖P_m‖‖e‖)², peaked at {_g(lemma['cubic_peak'])} N against "
            f"{_g(lemma['linear_peak'])} N for k_2 Bᵀ P_m e: the matching error is held by the "
            "k_2 term and the adaptation, not by the finite-time mechanism of the proof.",
        ]
    fits = {k: _g(f.relative()) for k, f in c.fits.items()}
    lines += [
        "",
        "### Controller",
        "",
        f"- HONN gains network: inputs {', '.join(c.basis.inputs)}, order {c.basis.order}, "
        f"{c.basis.size} neurons; generator network: inputs {', '.join(c.basis_v.inputs)}, "
        f"order {c.basis_v.order}, {c.basis_v.size} neurons; controller state {c.nxc} numbers",
        f"- initial weights: {cfg.init}; least-squares fit, held-out RMS relative to the target: "
        f"gains {fits.get('gains', '—')}, v* {fits.get('v', '—')}",
        f"- adaptation Γ = {', '.join(f'{k} {_g(v)}' for k, v in cfg.gamma.items())}; σ = "
        f"{_g(cfg.sigma)}, σ_v = {_g(cfg.sigma_v)}; robust term k_r = {_g(cfg.k_r)}, "
        f"k_2 = {_g(cfg.k2)}, k_3 = {_g(c.k3)}, {cfg.robust} with boundary layer {_g(cfg.boundary)}",
        f"- regressors of (32): {cfg.regressors} ("
        + ("K̂ q̄_a + T̂ r_m, the paper's" if cfg.regressors == "state" else
           "K̂ [q_a - q_m; q̇_a] + T̂ (r_m - K_d q_m)") + f"); rate of (36): {cfg.law}"
        + ("" if b.design.limits.effort is None else
           f"; actuator limit {', '.join(_g(v) for v in b.design.limits.effort)} (anti-windup)"),
    ]
    a_max = c.a_max
    if a_max is not None:
        lines.append(f"- generator acceleration bounded: v̂ within ±{', '.join(_g(v) for v in a_max)}"
                     " (τ_max / M_a,ii at the plan's start: what the actuators can give)")
    if cfg.outer_loop is not None:
        o = cfg.outer_loop
        lines.append(f"- outer loop (a deviation from the paper): the passive target leans by "
                     f"clip(g_λ · (-ω² δq_a - 2ζω δq̇_a), ±{_g(o['max_lean'])}), δ the actuated "
                     f"joints' departure from the plan, ω = {_g(o['omega'])} 1/s, ζ = "
                     f"{_g(o['zeta'])}, g_λ = -M_ba/(∂g_b/∂q_b) at the plan's start"
                     + ("; δq̇_a also counts the change the passive joint's settling will make "
                        "(predict)" if o["predict"] else ""))
    if c.rail is not None:
        lines.append(supervisor_line(c.rail, b.dynamics.robot.joint_names))
    if b.design.limits.position is not None:
        lines.append("- travel limits: " + ", ".join(
            f"{name} [{_g(p[0])}, {_g(p[1])}]" for name, p in
            zip(b.dynamics.robot.joint_names, b.design.limits.position) if p is not None))
    if b.estimator is not None:
        est = b.estimator
        lines += [f"- positions-only step `ctrl_step_q`: encoders "
                  f"{', '.join(_g(r) for r in est.sensing.resolution)} (m or rad per count), "
                  f"velocity by difference through a {_g(est.sensing.cutoff)} Hz low-pass "
                  f"({est.rule})"]
    lines += [
        "",
        "### Figures",
        "",
    ]
    lines += [f"![{p.stem}](plots/{p.name})" for p in figures]
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return text.replace("|", "\\|")


def _vector(values, digits: int = 4) -> str:
    return "(" + ", ".join(f"{v:.{digits}g}" for v in values) + ")"


def _chosen(dq0: tuple) -> str:
    """Which initial velocities the plan chose (``plan.dq0`` entries given as ``None``)."""
    free = [i for i, v in enumerate(dq0) if v is None]
    return "" if not free else (f" (entries {free} chosen by the plan: the least-squares "
                                "initial velocity that keeps those joints from drifting)")


def robot_table(robot) -> str:
    """The robot's parameters as a markdown table (SI units)."""
    rows = ["| joint | type | axis | origin xyz, m | origin rpy, rad | mass, kg | com, m | "
            "inertia about the com (xx, yy, zz, xy, xz, yz), kg·m² |",
            "|---|---|---|---|---|---|---|---|"]
    for link in robot.links:
        I = np.array(link.inertia)
        kind = link.joint + ("" if link.actuated else ", passive")
        rows.append(f"| {link.name} | {kind} | {_vector(link.axis)} | {_vector(link.origin_xyz)} | "
                    f"{_vector(link.origin_rpy)} | {link.mass:.4g} | {_vector(link.com)} | "
                    f"{_vector([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])} |")
    return "\n".join(rows)


def _symbolic_blocks(b: Build) -> list[str]:
    """Every derived matrix as text with its common subexpressions named (``@k``)."""
    d, part, gains = b.dynamics, b.partition, b.gains
    symbolic = {"M": d.M, "C": d.C, "g": d.g}
    symbolic.update({k: getattr(part, k) for k in BLOCK_NAMES})
    blocks = [format_symbolic(*_DISPLAY[key], expr) for key, expr in symbolic.items()]
    blocks += [format_symbolic(label, note, expr) for label, note, expr in (
        ("K", "(26)", gains.K), ("L", "(27)", gains.L), ("T", "(27)", gains.T),
        ("G", "(26)", gains.G))]
    return blocks


def _continuation_line(b: Build) -> str:
    """One line on how the controller runs past the finite-horizon tables."""
    cont = b.reference.continuation
    if cont.kind == "hold":
        return (f"past t = {cont.t_switch:g} s the controller holds the plan's last posture "
                "(the target has no period and is at rest there)")
    res, jump = cont.residual, cont.jump
    return (f"past t = {cont.t_switch:g} s (tick {cont.k_switch}) the controller reads the "
            f"steady-state gains and the periodic costate of the target's period "
            f"{cont.period:.6g} s ({cont.source}), at (t - {cont.t_switch:g}) mod P; the plan's "
            f"last period is closed (its drift: q_ad {_measured(res['q_ad'])}, dq_ad "
            f"{_measured(res['dq_ad'])}, v {_measured(res['v'])}); at the switch F_eta moves by "
            f"{_measured(jump['F_eta'])}, Kd by {_measured(jump['Kd'])}, Cd by "
            f"{_measured(jump['Cd'])}")


def _margins_line(m: dict) -> str:
    """The certificate's lag and delay margins, in one line."""
    def upto(value, fails, unit, scale=1.0):
        if value is None or value != value:
            return "not measured" if fails is None else \
                f"none: it fails at the certified {fails * scale:.3g} {unit}"
        shown = f"{value * scale:.3g} {unit}"
        return shown + (f" (fails at {fails * scale:.3g})" if fails is not None
                        else " (the search's end)")

    return (f"- margins (nominal plant, the design's noise, {m['paths']} paths of "
            f"{m['horizon']:g} s, the rest of the rig as certified): actuator lag up to "
            f"{upto(m['lag_s'], m['lag_fails_s'], 'ms', 1e3)}, measurement delay up to "
            f"{upto(m['delay_periods'], m['delay_fails_periods'], 'periods')}")


def _long_run_line(run: dict | None, units: str) -> str:
    """The certificate's long run, in one line."""
    if run is None or not run["paths"]:
        return "- long run: not run"
    points = run["points"]
    failing = [p for p in points if p["failed"]]
    text = (f"- long run: the first {run['paths']} paths of every point continued to "
            f"{run['horizon']:g} s: {run['failed']} of {run['paths'] * len(points)} failed"
            + (f" (worst: plant {max(failing, key=lambda p: p['failed'])['mismatch']!r})"
               if failing else ""))
    if run["rms_max"] is not None:
        top = max((p for p in points if p["rms_max"] is not None), key=lambda p: p["rms_max"])
        text += (f"; the passive joint's RMS over {run['window']} s at most "
                 f"{run['rms_max']:.3g} {units} (plant {top['mismatch']!r}, noise "
                 f"×{top['noise_scale']:g})")
    ratio = run["last_minute_over_window"]
    if ratio is not None:
        text += f"; its median at most {ratio:.3g}× the same paths' over the certificate window"
    return text


def certificate_section(b: Build, cert: dict) -> list[str]:
    """The report's section on the closed-loop certificate (:mod:`pjnn_sym.certify`)."""
    robot = b.design.robot
    units_b = "rad" if robot.links[-1].is_revolute else "m"
    effort_units = ", ".join(f"{j} {'N m' if link.is_revolute else 'N'}"
                             for j, link in zip(robot.joint_names[:-1], robot.links[:-1]))
    req, env = cert["requirements"], cert["envelope"]
    if "artefact" not in cert:  # the closed loop did not run
        return ["## Certificate", "", f"**FAILED**, {cert['closed_loop']}:", ""] + \
            [f"- {f}" for f in cert["failures"]] + [""]
    art, meas = cert["artefact"], cert["measurement"]
    lines = ["## Certificate", "",
             f"**{'PASSED' if cert['passed'] else 'FAILED'}**: the generated `{art['file']}` "
             f"(SHA-256 `{art['sha256'][:16]}…`; {', '.join(f'`{f}`' for f in art['functions'])}), "
             f"compiled (`{art['compiler']}`), on {cert['paths']} paths: "
             f"{env['paths']} per point, {len(cert['points'])} points (plants × noise "
             f"multiples), {req['horizon']:g} s each from rest on the plan with "
             f"q_b(0) = {env['start']:g} {units_b}, seed {env['seed']}.", "",
             f"- what the controller sees: encoder resolution "
             f"{meas['resolution'] if meas['resolution'] else 'exact'}, velocity "
             f"{meas['velocity']}, {meas['delay_periods']} period(s) of delay",
             f"- requirements: P(a path fails) ≤ {req['fall']:g} at 95 % (fails: "
             f"|q_b| ≥ {req['fall_angle']:g} {units_b}"
             + (", or leaves limits.position" if req["travel"] else "") + ")"
             + (f"; RMS p95 over {req['window']} s ≤ {req['rms']:g} {units_b}"
                if req["rms"] is not None else "")
             + (f"; peak effort ≤ {req['effort']} ({effort_units})"
                if req["effort"] is not None else "")
             + f"; HONN fits ≤ {req['fit']:g} held-out relative RMS (measured "
             + ", ".join(f"{k} {v:.3g}" for k, v in cert["fits"].items()) + ")",
             f"- the rig: {cert['rig']}",
             f"- the plants: {env['box'] or 'the list given in the design'}",
             f"- worst point: plant {cert['worst_point']['mismatch']!r}, noise "
             f"×{cert['worst_point']['noise_scale']:g}: bound {cert['fail_bound']:.3g}",
             _margins_line(cert["margins"]), _long_run_line(cert.get("long_run"), units_b), ""]
    if cert["failures"]:
        lines += ["Failed:", ""] + [f"- {f}" for f in cert["failures"]] + [""]
    lines += [f"| plant | noise × | paths | fell | left limits | P(fail) ≤ (95 %) | RMS p50 "
              f"({units_b}) | RMS p95 | RMS p95 ≤ (95 %) | peak effort ({effort_units}) | "
              "actuated travel |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in cert["points"]:
        def fmt(v):
            return "–" if v is None else f"{v:.3g}"

        travel = "; ".join(f"{fmt(lo)} … {fmt(hi)}" for lo, hi in p["travel"])
        lines.append(f"| {p['mismatch']} | {p['noise_scale']:g} | {p['paths']} | {p['fell']} | "
                     f"{p['left_limits']} | {fmt(p['fail_bound'])} | {fmt(p['rms_p50'])} | "
                     f"{fmt(p['rms_p95'])} | {fmt(p['rms_p95_bound'])} | "
                     f"{', '.join(fmt(v) for v in p['peak_effort'])} | "
                     f"{travel} |")
    return lines + [""]


def design_report(b: Build, command: str, manifest_sha256: str, figures: list,
                  closed_loop=None, closed_loop_figures: list = (), study_section: str = "",
                  rows: list | None = None, certificate: dict | None = None) -> str:
    """``report.md`` of a design: parameters, derived matrices, the verification of every stage,
    the offline design's plots, a short closed loop, and the tracking study if one was run.

    Parameters
    ----------
    closed_loop : study.Study or None
        The design run's own closed loop (nominal plant, the design's noise, one seed).
    study_section : str
        The section ``pjnn-sym simulate`` wrote (kept while the manifest is the same).
    rows : list, optional
        The verification rows (default :func:`verification_rows`; the design run adds the
        generated C's, :func:`generated_c_row`).
    """
    design, robot = b.design, b.design.robot
    lines = [
        f"# {design.name}: design report",
        "",
        f"{design.description}." if design.description else "",
        "",
        f"Written by `{command}` for the design whose `manifest.json` has SHA-256 "
        f"`{manifest_sha256}`; for the designs shipped with pjnn_sym a test fails when the "
        "report is stale.",
        "",
        "## Robot",
        "",
    ]
    if design.source:
        lines += [design.source, ""]
    lines += [
        f"n = {robot.n} joints, q = [{', '.join(robot.joint_names)}]; the last is passive. "
        f"Gravity {_vector(robot.gravity)} m/s² in the base frame. Each joint is placed in the "
        "previous link's frame by its origin (URDF convention, R = Rz(yaw) Ry(pitch) Rx(roll)); "
        "the centre of mass and inertia are in the joint's link frame.",
        "",
        robot_table(robot),
        "",
        "## Derived model",
        "",
        "M, C (Christoffel form) and g of (5), the blocks of (4), the subsystem matrices of "
        "(6)–(12) and the ideal gains (26)–(27) in the reference model's symbols Md, Kd, Cd. "
        "`@k` names a common subexpression of one matrix, defined under it (`where`).",
        "",
        "<details><summary>symbolic matrices</summary>",
        "",
        "```text",
    ]
    lines += "\n\n".join(_symbolic_blocks(b)).splitlines()
    lines += ["```", "", "</details>", "", "## Verification", "",
              f"Measured at {b.properties.samples} seeded states (dynamics) and "
              f"{b.partition_report.samples} (partition). A check with a numeric bound that "
              "fails stops the run before anything is written; the others are measurements. "
              f"A residual below {RESIDUAL_FLOOR:g} is at the level of rounding, where its "
              "digits depend on the machine's floating-point kernels: it is shown as "
              f"< {RESIDUAL_FLOOR:g} (the design run prints it in full).",
              "", "| stage | check | measured | bound |", "|---|---|---|---|"]
    lines += [f"| {stage} | {_cell(name)} | {_measured(value)} | {_cell(bound)} |"
              for stage, name, value, bound in (verification_rows(b) if rows is None else rows)]
    lines += [""]
    if b.reference is None:
        lines += ["## Reference design", "",
                  "This design has no reference design (no `lqr=`/`plan=`): the generated folder "
                  "holds the dynamics functions only, and there is no plan, LQR or closed loop "
                  "to show.", ""]
    else:
        ref, lqr = design.reference, b.lqr
        w = lqr.weights
        posture = ref.target.posture
        lines += [
            "## Reference design",
            "",
            f"- passive target q_bd = `{ref.target.text}`, reference model (45) k1 = "
            f"{ref.target.k1:g} 1/s², k2 = {ref.target.k2:g} 1/s; plan from q0 = "
            f"{_vector(b.plan.q0)}, dq0 = {_vector(b.plan.dq0)}" + _chosen(ref.dq0),
            "- v* of (46): " + ("the minimum-norm solution" if posture is None else
                                f"with the posture home = {list(posture.home)}, kp = "
                                f"{posture.kp:g} 1/s², kd = {posture.kd:g} 1/s in the null space "
                                "of M_ba"),
            f"- LQR (19): Q = {np.array2string(w.Q, precision=4, separator=', ')}, M_d = "
            f"{np.array2string(w.M_d, precision=4, separator=', ')}, horizon [{w.t0:g}, "
            f"{w.tf:g}] s, table step {ref.step:g} s",
            "- continuation: " + _continuation_line(b),
            "",
        ]
        lines += [f"![{p.stem}](plots/{p.name})" for p in figures]
        lines += [""]
    if certificate is not None:
        lines += certificate_section(b, certificate)
    if b.control is not None and closed_loop is not None:
        c, cfg = b.controller, b.controller.config
        sc = closed_loop.scenario
        fits = ", ".join(f"{'gains' if k == 'gains' else 'v*'} {_g(f.relative())}"
                         for k, f in c.fits.items())
        lines += [
            "## Closed loop",
            "",
            f"The generated controller on the nominal plant with the design's noise "
            f"({', '.join(_g(v) for v in closed_loop.noise)}), seed 0, passive starts "
            f"{', '.join(_g(v) for v in sc.starts)} rad, {_g(sc.t_end)} s at dt = {_g(cfg.dt)} s, "
            f"against the ideal model-based controller and a discrete LQR (the peers of "
            f"`pjnn-sym simulate`). HONN: inputs {', '.join(c.basis.inputs)} (order "
            f"{c.basis.order}, {c.basis.size} neurons) and {', '.join(c.basis_v.inputs)} "
            f"(order {c.basis_v.order}, {c.basis_v.size} neurons); {c.nxc} numbers of state; "
            f"initial weights {cfg.init} (held-out fit error {fits}); it reads the "
            f"finite-horizon tables on [{_g(w.t0)}, {_g(b.reference.continuation.t_switch)}] s, "
            "then their continuation (reference design).",
            "",
            study_table(closed_loop),
            "",
        ]
        lines += [f"![{p.stem}](plots/{p.name})" for p in closed_loop_figures]
        lines += [""]
    text = "\n".join(lines).rstrip("\n") + "\n"
    if study_section:
        text += "\n" + study_section
    return text
