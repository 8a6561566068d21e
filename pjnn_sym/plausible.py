"""Plausibility bounds of the measured state: what the typed C API accepts as a sensor sample.

A finite sample can still be impossible (a velocity of 1e30 m/s, a cart 1e10 m down its rail);
fed to the controller it drives the weight laws and the learned state far from anything the
design saw. ``<name>_ctrl_step`` checks every component of ``x = [q; q̇]`` against the bounds
computed here and returns ``<NAME>_E_RANGE`` (zero effort, the controller untouched) outside
them. The bounds are loose on purpose: they catch samples the rig cannot produce, not a closed
loop that wanders; the tests check that the shipped designs' closed loops stay well inside.

Per joint ``j``:

- position: a declared travel ``[lo, hi]`` widened by ``POSITION_MARGIN`` of its span on each
  side (a sample that far past a hard stop is not a position); without one, the plan's range
  widened by its span and one turn (revolute) or ``UNDECLARED_TRAVEL`` (prismatic);
- velocity: a declared ``limits.velocity`` times ``1 + VELOCITY_MARGIN``; without one, a bound
  derived from the dynamics: ``VELOCITY_FACTOR · sqrt(2 a_j d_j)``, the speed reached by
  accelerating at ``a_j`` across the joint's whole plausible travel ``d_j``, where ``a_j`` is the
  largest ``|q̈_j|`` of the robot at rest (``q̈ = M⁻¹(I0ᵀ τ_a − g)``) over seeded positions in the
  position bounds and every corner of the effort box ``±τ_max`` (without actuator limits, twice
  the largest effort the nominal plan needs); never less than ``VELOCITY_FACTOR`` times the
  plan's own peak speed.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .ledger import rounded

if TYPE_CHECKING:
    from .design import Design
    from .dynamics import Dynamics
    from .plan import Plan

POSITION_MARGIN = 0.25  # of the declared span, on each side
UNDECLARED_TRAVEL = 10.0  # m: a prismatic joint without declared travel, beyond the plan's range
VELOCITY_MARGIN = 0.5  # above a declared velocity limit
VELOCITY_FACTOR = 2.0  # on the derived speed (Coriolis terms and pumping are left out of a_j)
SAMPLES = 256  # seeded positions at which a_j is evaluated
SEED = 20261220


@dataclass(frozen=True)
class Bounds:
    """Bounds of ``x = [q; q̇]`` (``2n`` each, SI units) and how each was set."""

    lower: tuple
    upper: tuple
    rules: tuple

    def as_dict(self) -> dict:
        return {"x_min": list(self.lower), "x_max": list(self.upper), "rules": list(self.rules),
                "check": "ctrl_start, ctrl_step and ctrl_step_q return E_RANGE (tau_a = 0, the "
                         "controller untouched) when a component of x (of q, and of the "
                         "estimate x_hat, for ctrl_step_q) is outside [x_min, x_max]"}


def _position(design: Design, plan: Plan, j: int) -> tuple[float, float, str]:
    link = design.robot.links[j]
    declared = design.limits.position
    if declared is not None and declared[j] is not None:
        lo, hi = declared[j]
        margin = POSITION_MARGIN * (hi - lo)
        return lo - margin, hi + margin, f"travel ±{POSITION_MARGIN:g} of its span"
    column = np.column_stack([plan.q_ad, plan.q_b])[:, j]
    span = float(column.max() - column.min())
    extra = 2 * np.pi if link.is_revolute else UNDECLARED_TRAVEL
    return (float(column.min()) - span - extra, float(column.max()) + span + extra,
            "plan range ± (its span + " + ("one turn)" if link.is_revolute
                                           else f"{UNDECLARED_TRAVEL:g} m)"))


def _effort_box(effort: tuple | None, dynamics: Dynamics, plan: Plan) -> np.ndarray:
    """The corners of the effort box, ``(2^(n-1), n-1)``."""
    if effort is None:
        n = dynamics.n
        q = np.column_stack([plan.q_ad, plan.q_b])
        dq = np.column_stack([plan.dq_ad, plan.dq_b])
        ddq = np.column_stack([plan.v, np.gradient(plan.dq_b, plan.t)])
        M, C, g = (dynamics.function(k) for k in ("M", "C", "g"))
        needed = np.zeros(n - 1)
        for k in range(0, len(plan.t), max(1, len(plan.t) // 200)):
            full = (np.array(M(q[k])) @ ddq[k] + np.array(C(q[k], dq[k])) @ dq[k]
                    + np.array(g(q[k])).ravel())
            needed = np.maximum(needed, np.abs(full[: n - 1]))
        effort = 2.0 * np.maximum(needed, 1e-9)
    return np.array(list(itertools.product(*[(-e, e) for e in effort])))


def plausibility_bounds(design: Design, dynamics: Dynamics, plan: Plan) -> Bounds:
    """The bounds of the sensor samples the typed C API accepts (module docstring); computed
    once per build, by the control stage (:attr:`pjnn_sym.stages.ControlDesign.bounds`).

    Parameters
    ----------
    design : Design
        Its robot and declared limits (travel, velocity, effort) are used.
    dynamics : Dynamics
        The nominal robot.
    plan : Plan
        The nominal plan.

    Returns
    -------
    Bounds
        Rounded to ``ledger.DIGITS`` significant digits (identical bytes on every machine).
    """
    n = dynamics.n
    positions = [_position(design, plan, j) for j in range(n)]
    lo = np.array([p[0] for p in positions])
    hi = np.array([p[1] for p in positions])
    rng = np.random.default_rng(SEED)
    q = lo + (hi - lo) * rng.random((SAMPLES, n))
    corners = _effort_box(design.limits.effort, dynamics, plan)
    ddq = dynamics.function("ddq").map(SAMPLES * len(corners))
    qs = np.repeat(q, len(corners), axis=0)
    taus = np.tile(corners, (SAMPLES, 1))
    accel = np.abs(np.array(ddq(qs.T, np.zeros_like(qs.T), taus.T))).max(axis=1)
    plan_speed = np.abs(np.column_stack([plan.dq_ad, plan.dq_b])).max(axis=0)
    declared = design.limits.velocity
    speeds, rules = [], [p[2] for p in positions]
    for j in range(n):
        if declared is not None and declared[j] is not None:
            speeds.append((1 + VELOCITY_MARGIN) * declared[j])
            rules.append(f"limits.velocity × {1 + VELOCITY_MARGIN:g}")
        else:
            derived = np.sqrt(2.0 * accel[j] * (hi[j] - lo[j]))
            speeds.append(VELOCITY_FACTOR * max(derived, plan_speed[j]))
            rules.append(f"{VELOCITY_FACTOR:g} sqrt(2 a d), a = {accel[j]:.4g} at rest, d = "
                         f"{hi[j] - lo[j]:.4g}")
    speeds = np.array(speeds)
    return Bounds(tuple(rounded(np.concatenate([lo, -speeds]), name="bounds.low").tolist()),
                  tuple(rounded(np.concatenate([hi, speeds]), name="bounds.high").tolist()),
                  tuple(rules))
