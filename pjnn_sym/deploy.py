"""Stage 'codegen', deployment part: the typed C API, the closed-loop demo program and the build
files of a generated folder (docs/guide.md, "The generated folder" and "Deploying").

For a design with a controller, ``<name>_api.h`` / ``<name>_api.c`` wrap the CasADi functions
in one struct per controller that the user allocates (static or on the stack; no heap, no
global state, so several controllers in one process do not interfere):

.. code-block:: c

    <name>_ctrl c;                       /* holds xc and the CasADi work arrays */
    <name>_ctrl_start(&c, x);            /* controller_start(x): a bumpless start at x */
    int rc = <name>_ctrl_step(&c, x, k, tau_a);   /* one period, tick k: t = T0 + k DT */

``<name>_ctrl_step`` returns ``<NAME>_OK`` (0) or a documented nonzero code: a non-finite
measurement (``<NAME>_E_INPUT``), a finite measurement outside the plausibility bounds
of :mod:`pjnn_sym.plausible` (``<NAME>_E_RANGE``), a tick that is not after the last one
(``<NAME>_E_TIME``), a controller that was not started (``<NAME>_E_START``), a step whose
result is not finite (``<NAME>_E_OUTPUT``), or a NULL argument (``<NAME>_E_NULL``). The tick
is an integer: past the finite-horizon tables the controller reads their continuation at an
exact integer phase (:func:`period_ticks`), so it runs for as long as it is called, in float
too. On any nonzero code ``tau_a`` is
set to 0 (when it is not NULL) and the controller state is left untouched: a bad sensor sample
does not poison the learned weights. The step is computed into scratch space and copied into
the state only when everything is finite.

``<name>_demo.c`` simulates the plant (``plant_step``) under the controller in C, with a small
built-in PRNG (xorshift64*, Box–Muller) for ``dW``, writes CSV (the columns of
:func:`demo_columns`) and exits nonzero if the passive joint falls or a value turns non-finite;
:func:`demo_increments` reproduces its ``dW`` in Python.

The texts are the templates ``api.h``, ``api.c``, ``demo.c`` and ``CMakeLists.txt`` of
``pjnn_sym/templates/``, with the fragments of ``templates/api/`` where a design has actuator or
travel limits, a velocity estimator or a failed certificate (:func:`pjnn_sym.render.render`);
this module computes their values.
"""

from __future__ import annotations

import numpy as np

from .errors import ModelError
from .plan import rig_start
from .render import render
from .stages import Build

FALL_ANGLE = 0.5  # rad: the demo's "fallen" threshold of the passive joint
DEMO_SECONDS = 20.0
DEMO_SEED = 1


def _macro(name: str) -> str:
    return name.upper()


def _real(value) -> str:
    """``value`` as a C constant of type ``casadi_real``."""
    return f"((casadi_real){value!r})"


def _work(unit: str, functions) -> dict:
    """The values ``<unit>_SZ_ARG``, ``_RES``, ``_IW``, ``_W``: the largest work sizes over
    ``functions`` (CasADi ``sz_arg, sz_res, sz_iw, sz_w``)."""
    return {f"{unit}_SZ_{key.upper()}": max(max(getattr(fn, f"sz_{key}")() for fn in functions), 1)
            for key in ("arg", "res", "iw", "w")}


def _section(template: str, **values) -> str:
    """A fragment that is set off by a blank line from the text before it."""
    return "\n" + render(template, **values)


def _uncertified(N: str, name: str, certificate: dict | None) -> str:
    """The guard of an API whose closed-loop certificate did not pass (empty otherwise)."""
    if certificate is None or certificate.get("passed", False):
        return ""
    first = certificate["failures"][0] if certificate["failures"] else "see manifest.json"
    return _section("api/uncertified.h", MACRO=N, NAME=name, FAILURE=first.replace("*/", "* /"))


def _limits(b: Build, N: str) -> tuple[str, str]:
    """The header's comment lines and macros of the actuator and travel limits."""
    links = b.design.robot.links
    effort, position = b.design.limits.effort, b.design.limits.position
    if effort is None:
        doc, macros = render("api/effort_free.h"), ""
    else:
        doc = render("api/effort_limits.h", MACRO=N)
        macros = "".join(
            f"#define {N}_TAU_MAX_{i} {_real(v)} /* {link.name}, "
            f"{'N m' if link.is_revolute else 'N'} */\n"
            for i, (v, link) in enumerate(zip(effort, links[:-1])))
    if position is not None:
        doc += render("api/travel_limits.h", MACRO=N)
        macros += "".join(
            f"#define {N}_Q_MIN_{j} {_real(p[0])} /* {link.name}, "
            f"{'rad' if link.is_revolute else 'm'} */\n"
            f"#define {N}_Q_MAX_{j} {_real(p[1])}\n"
            for j, (p, link) in enumerate(zip(position, links)) if p is not None)
    return doc, macros


def _range_macros(b: Build, N: str) -> str:
    """The plausibility bounds of x = [q; dq] as macros, each with its joint, unit and rule."""
    bounds = b.bounds
    links = b.design.robot.links
    units = [("rad" if link.is_revolute else "m") for link in links]
    units += [u + "/s" for u in units]
    symbols = [f"q[{j}] ({link.name})" for j, link in enumerate(links)]
    symbols += [f"dq[{j}]" for j in range(b.dynamics.n)]
    return "".join(
        f"#define {N}_X_MIN_{k} {_real(lo)} /* {symbol}, {unit}: {rule} */\n"
        f"#define {N}_X_MAX_{k} {_real(hi)}\n"
        for k, (lo, hi, symbol, unit, rule) in enumerate(zip(
            bounds.lower, bounds.upper, symbols, units, bounds.rules)))


def api_header(b: Build, certificate: dict | None = None) -> str:
    """``<name>_api.h``: dimensions, period, return codes, the controller and plant structs;
    for a ``certificate`` that did not pass, an ``#error`` unless the integrator defines
    ``<NAME>_ACCEPT_UNCERTIFIED``."""
    name = b.design.name
    N = _macro(name)
    c = b.controller
    n = b.dynamics.n
    est = b.estimator
    w = b.design.reference.weights
    limits_doc, limit_macros = _limits(b, N)
    if est is None:
        estimator = dict(EST_MACROS="", EST_FIELDS="", EST_DECL="")
    else:
        estimator = dict(
            EST_MACROS=render("api/estimator_macros.h", MACRO=N, NE=est.ne,
                              CUTOFF=_real(est.sensing.cutoff)),
            EST_FIELDS=render("api/estimator_fields.h", MACRO=N),
            EST_DECL=_section("api/estimator_decl.h", MACRO=N, NAME=name, RESOLUTION=", ".join(
                f"{r:.6g}" for r in est.sensing.resolution)))
    return render("api.h", NAME=name, MACRO=N, LIMITS_DOC=limits_doc,
                  UNCERTIFIED=_uncertified(N, name, certificate),
                  NQ=n, NU=n - 1, NX=2 * n, NXC=c.nxc, DT=_real(c.config.dt),
                  T_START=_real(w.t0), T_FINAL=_real(w.tf), **_time_macros(b),
                  LIMIT_MACROS=limit_macros, RANGE_MACROS=_range_macros(b, N),
                  **_work("CTRL", [c.step, c.init, c.start]
                          + ([est.step] if est is not None else [])),
                  **_work("PLANT", [b.plant_step]), **estimator)


def api_source(b: Build) -> str:
    """``<name>_api.c``: the wrappers (finite checks, scratch step, copy on success)."""
    name = b.design.name
    N = _macro(name)
    c = b.controller
    states = range(2 * b.dynamics.n)
    if b.estimator is None:
        estimator = dict(EST_RESET="", EST_SOURCE="")
    else:
        estimator = dict(EST_RESET=render("api/estimator_reset.c"),
                         EST_SOURCE=_section("api/estimator.c", NAME=name, MACRO=N))
    return render("api.c", NAME=name, MACRO=N, TIME_BODY=_time_body(b, N),
                  X_MIN=", ".join(f"{N}_X_MIN_{k}" for k in states),
                  X_MAX=", ".join(f"{N}_X_MAX_{k}" for k in states), **estimator)


PHASE_BITS = 32  # fraction bits of the periodic phase, in ticks


def period_ticks(period: float, dt: float) -> int:
    """The period in ticks as a fixed-point integer, ``round(P / dt · 2^32)``: the phase
    ``(k - k_s) · 2^32 mod`` this number is exact integer arithmetic, and the rounding of the
    period moves the phase by at most 2^-33 ticks per period (about 1e-4 ticks after 49 days
    at 1 kHz)."""
    return int(round(period / dt * 2.0 ** PHASE_BITS))


def _time_macros(b: Build) -> dict:
    cont = b.reference.continuation
    if cont.kind == "periodic":
        period, doc = _real(cont.period), f"s, of the target ({cont.source})"
        what = (f"the steady-state gains and the periodic costate of the target's period "
                f"{cont.period:.10g} s, read at the phase (t - T_SWITCH) mod PERIOD")
    else:
        period, doc = "((casadi_real)0)", "none: the last posture is held"
        what = "the values at T_SWITCH held: the plan's last posture, at rest"
    return dict(K_SWITCH=cont.k_switch, T_SWITCH=_real(cont.t_switch), PERIOD=period,
                PERIOD_DOC=doc, CONTINUATION_DOC=what)


def _time_body(b: Build, N: str) -> str:
    """The body of ``table_time(k)`` in ``<name>_api.c``: ``T0 + k DT`` up to the switch, then
    the held ``T_SWITCH`` or ``T_SWITCH + phase``, the phase an integer remainder of
    :func:`period_ticks` (shifted in steps that cannot overflow 64 bits)."""
    cont = b.reference.continuation
    linear = f"{N}_T0 + (casadi_real)k * {N}_DT"
    if cont.kind == "hold":
        return f"  return k <= {N}_K_SWITCH ? {linear} : {N}_T_SWITCH;\n"
    dt = b.design.controller.dt
    fixed = period_ticks(cont.period, dt)
    room = 64 - fixed.bit_length()  # r < fixed: r << room cannot overflow 64 bits
    if room < 1:
        raise ModelError(f"design {b.design.name!r}: the period {cont.period:g} s is too many "
                         f"control periods ({cont.period / dt:.3g}) for a 64-bit phase")
    shifts = [min(room, PHASE_BITS - done) for done in range(0, PHASE_BITS, room)]
    lines = [f"  const uint64_t period = UINT64_C({fixed}); /* ticks per period, times 2^{PHASE_BITS} */",
             "  uint64_t r;",
             f"  if (k <= {N}_K_SWITCH) return {linear};",
             f"  r = (k - {N}_K_SWITCH) % period; /* then (k - K_SWITCH) 2^{PHASE_BITS} mod period */"]
    lines += [f"  r = (r << {shift}) % period;" for shift in shifts]
    lines += ["  if (r == 0) return "  # a whole number of periods on: the periodic row, not t_s's
              f"{N}_T_SWITCH + {N}_PERIOD;",
              f"  return {N}_T_SWITCH + (casadi_real)(r >> {PHASE_BITS}) * {N}_DT",
              f"         + (casadi_real)(r & UINT64_C(0xffffffff)) * ({N}_DT / (casadi_real)4294967296.0);"]
    return "\n".join(lines) + "\n"


def demo_columns(names) -> list[str]:
    """The header of the demo's CSV for the joints ``names`` (``robot.joint_names``, the
    passive joint last): ``t``, the positions ``q_<joint>``, the velocities ``dq_<joint>``,
    the efforts ``tau_<joint>`` of the actuated joints."""
    names = list(names)
    return (["t"] + [f"q_{j}" for j in names] + [f"dq_{j}" for j in names]
            + [f"tau_{j}" for j in names[:-1]])


def demo_source(b: Build) -> str:
    """``<name>_demo.c``: the closed loop in C, CSV out, exit 1 if the passive joint falls."""
    name = b.design.name
    ref = b.design.reference
    steps = int(round(DEMO_SECONDS / b.design.controller.dt))
    return render("demo.c", NAME=name, MACRO=_macro(name), FALL_ANGLE=FALL_ANGLE, STEPS=steps,
                  SEED=DEMO_SEED,
                  X_START=", ".join(repr(float(v)) for v in rig_start(b.plan, ref.dq0)),
                  COLUMNS=",".join(demo_columns(b.design.robot.joint_names)))


def demo_increments(steps: int, n: int, dt: float, seed: int = DEMO_SEED) -> np.ndarray:
    """The demo's ``dW`` (``(steps, n)``), reproduced bit for bit in Python (same xorshift64*,
    same Box–Muller, same libm)."""
    import math

    mask = (1 << 64) - 1
    state = seed or 1

    def next_u64() -> int:
        nonlocal state
        state ^= state >> 12
        state ^= (state << 25) & mask
        state ^= state >> 27
        return (state * 2685821657736338717) & mask

    def uniform() -> float:
        return ((next_u64() >> 11) + 1.0) * (1.0 / 9007199254740992.0)

    out = np.empty((steps, n))
    pair: list[float] = []
    root = math.sqrt(dt)
    for k in range(steps):
        for i in range(n):
            if not pair:
                r = math.sqrt(-2.0 * math.log(uniform()))
                phi = 6.283185307179586 * uniform()
                pair = [r * math.sin(phi), r * math.cos(phi)]  # popped from the end: cos first
            out[k, i] = root * pair.pop()
    return out


def cmakelists(name: str) -> str:
    """A CMakeLists.txt usable standalone or through ``add_subdirectory``."""
    return render("CMakeLists.txt", NAME=name, MACRO=_macro(name))
