"""The rail supervisor: a stopping-distance bound on the outer loop's lean (docs/rail.md, "The
rail as a constraint").

The outer loop (:mod:`pjnn_sym.controller`) leans the passive target by ``λ``; held, a lean moves
the actuated joints away from the plan with the acceleration ``c λ``, ``c = g_λ / ‖g_λ‖²`` (the
minimum-norm inverse of ``λ = g_λ · a``). Its linear law keeps them near the plan, but it knows
nothing of their travel limits. The supervisor bounds the lean so that each actuated joint with
a travel limit ``[lo, hi]`` can still stop inside ``[lo + margin, hi - margin]``.

Joint ``i`` at ``q`` moving at ``v`` (the measured velocity, plus the change the passive joint's
settling will make when the outer loop predicts it) stops after ``v T + v²/(2 b)`` when it is
braked with the largest lean: first a reaction time ``T`` (the passive joint must turn to the
lean, and to turn it the actuated joint first moves the wrong way), then the braking
acceleration ``b = λ_max |c_i| - max |v^p_i|``, what the largest lean gives beyond the plan's
own largest acceleration. The room left at the upper end is

    h⁺ = (hi - margin) - q - v T - (v⁺)² / (2 b),      v⁺ = max(v, 0),

and ``h⁻`` is its mirror at the lower end. The reaction term keeps its sign: moving away from an
end adds room, which damps the bound (without it the bound is a spring on the position alone, and
an actuation delay makes it ring and overrun). With a band ``w`` of room or more the supervisor does
nothing; with less, the largest lean allowed toward that end falls linearly, from ``+λ_max`` at
``h = w`` to ``-λ_max`` (a full brake) at ``h = 0``. The outer loop's lean is clipped into what
both ends allow, which lies within ``±λ_max``; where the two ends' bounds conflict (both ask for a
brake, in opposite directions: a travel too short for the speed), the bound on ``+λ`` holds.

The supervisor is part of the controller's expression, so it is generated into the same C; its
numbers are in the manifest's ``outer_loop.rail``. What it buys and costs is measured in
docs/rail.md: it is a bound on the stopping distance, not a proof that the joint stays on its
travel (the lean's effect is modelled, not guaranteed, and the noise can outrun any brake).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import validate
from .errors import ValidationError
from .ledger import rounded

RAIL_OPTIONS = ("max_lean", "reaction", "band", "margin")
BRAKE_FLOOR = 1.1  # the largest lean must give 10 % more than the plan's largest acceleration


def rail_options(value: object, outer_max_lean: float) -> dict | None:
    """Validate ``controller.outer_loop.rail`` (``None``: no supervisor).

    ``max_lean`` (rad or m of the passive joint, default four times the outer loop's): the
    largest lean the supervisor commands; ``reaction`` (s, default 0.5): ``T``; ``band`` (m or
    rad, default 0.2): the room at which it starts to act; ``margin`` (m or rad, default 0.05):
    kept from each travel limit. The defaults are the cart-pendulum's sweep (docs/rail.md).
    """
    if value is None:
        return None
    name = "controller.outer_loop.rail"
    options = validate.check_options(name, value, RAIL_OPTIONS)
    max_lean = validate.check_positive(f"{name}.max_lean",
                                       options.get("max_lean", float(f"{4.0 * outer_max_lean:.12g}")),
                                       "rad (or m) of the passive joint")
    if max_lean < outer_max_lean:
        raise ValidationError(f"{name}.max_lean",
                              f"{max_lean!r} is below the outer loop's max_lean "
                              f"{outer_max_lean!r}",
                              f"a lean >= {outer_max_lean!r}: the supervisor may only lean more")
    out = {"max_lean": max_lean,
           "reaction": validate.check_positive(f"{name}.reaction", options.get("reaction", 0.5),
                                               "s"),
           "band": validate.check_positive(f"{name}.band", options.get("band", 0.2), "m or rad")}
    margin = validate.check_real(f"{name}.margin", options.get("margin", 0.05))
    if margin < 0.0:
        raise ValidationError(f"{name}.margin", f"{margin!r} is negative",
                              "a distance >= 0 (m or rad) kept from each travel limit")
    out["margin"] = margin
    return out


@dataclass(frozen=True)
class RailGuard:
    """The supervisor's numbers (module docstring).

    Attributes
    ----------
    joints : tuple of int
        The actuated joints it guards (those with a travel limit that the lean moves).
    lo, hi : tuple of float
        Their guarded travel, ``[lo + margin, hi - margin]`` (m or rad).
    per_lean : tuple of float
        ``c_i``: the acceleration of joint ``i`` per unit lean (m/s² or rad/s² per rad).
    brake : tuple of float
        ``b_i = λ_max |c_i| - max |v^p_i|`` (m/s² or rad/s²).
    max_lean, reaction, band : float
        ``λ_max``, ``T`` and ``w``.
    """

    joints: tuple
    lo: tuple
    hi: tuple
    per_lean: tuple
    brake: tuple
    max_lean: float
    reaction: float
    band: float

    def as_dict(self, joint_names: tuple) -> dict:
        return {"joints": [joint_names[i] for i in self.joints], "lo": list(self.lo),
                "hi": list(self.hi), "per_lean": list(self.per_lean), "brake": list(self.brake),
                "max_lean": self.max_lean, "reaction": self.reaction, "band": self.band,
                "rule": "room_hi = hi - q - v T - v+^2/(2 brake), v+ = max(v, 0), v the "
                        "(predicted) velocity, and the mirror room_lo; toward each end the lean "
                        "is at most max_lean (1 - 2 clip(1 - room/band, 0, 1)) in the direction "
                        "per_lean moves the joint (where the two conflict, the bound on +lean "
                        "holds); both ends lie within +-max_lean"}


def rail_guard(options: Mapping | None, position: tuple | None, lean_gain: np.ndarray,
               plan_q: np.ndarray, plan_v: np.ndarray, joint_names: tuple) -> RailGuard | None:
    """The supervisor of the outer loop's lean for the travel limits ``position`` (per joint,
    ``(lo, hi)`` or ``None``), or ``None`` without ``options``.

    ``lean_gain`` is ``g_λ`` of the outer loop; ``plan_q``, ``plan_v`` the plan's actuated
    positions and accelerations ``(samples, n_a)``. Raises :class:`ValidationError` when no
    limited joint is moved by the lean, when the largest lean cannot out-brake the plan's own
    accelerations, or when the plan itself leaves the guarded travel.
    """
    if options is None:
        return None
    n_a = lean_gain.size
    if not float(lean_gain @ lean_gain) > 0.0:
        raise ValidationError("controller.outer_loop.rail", "the outer loop's lean moves no "
                              "actuated joint (its gain is zero)", "no rail")
    per_lean = lean_gain / float(lean_gain @ lean_gain)
    joints, lo, hi, brake = [], [], [], []
    for i in range(n_a):
        limit = None if position is None else position[i]
        if limit is None or abs(per_lean[i]) <= 1e-9 * float(np.max(np.abs(per_lean))):
            continue
        name = joint_names[i]
        low, high = limit[0] + options["margin"], limit[1] - options["margin"]
        if not low < high:
            raise ValidationError("controller.outer_loop.rail.margin",
                                  f"{options['margin']!r} leaves no travel of joint {name!r} "
                                  f"({limit[0]:g} … {limit[1]:g})",
                                  f"a margin below {(limit[1] - limit[0]) / 2:g}")
        if plan_q[:, i].min() < low or plan_q[:, i].max() > high:
            raise ValidationError("controller.outer_loop.rail",
                                  f"the plan moves joint {name!r} over {plan_q[:, i].min():.4g} "
                                  f"… {plan_q[:, i].max():.4g}, outside its guarded travel "
                                  f"{low:g} … {high:g}",
                                  "a smaller margin, a wider limits.position, or a plan that "
                                  "stays inside it")
        need = float(np.max(np.abs(plan_v[:, i])))
        available = options["max_lean"] * abs(per_lean[i])
        if available <= BRAKE_FLOOR * need:
            raise ValidationError("controller.outer_loop.rail.max_lean",
                                  f"{options['max_lean']!r} gives joint {name!r} at most "
                                  f"{available:.4g} of acceleration, not {BRAKE_FLOOR:g} times "
                                  f"the plan's own {need:.4g}: it could hardly brake",
                                  f"a lean above {BRAKE_FLOOR * need / abs(per_lean[i]):.4g}")
        joints.append(i)
        lo.append(low)
        hi.append(high)
        brake.append(available - need)
    if not joints:
        raise ValidationError("controller.outer_loop.rail", "has no actuated joint to guard",
                              "limits.position on an actuated joint that the outer loop's lean "
                              "moves, or no rail")
    per = rounded(per_lean[joints], name="controller.rail.per_lean")
    return RailGuard(tuple(joints), tuple(lo), tuple(hi), tuple(float(v) for v in per),
                     tuple(float(v) for v in rounded(np.array(brake),
                                                     name="controller.rail.brake")),
                     options["max_lean"], options["reaction"], options["band"])


def stopping_room(guard: RailGuard, k: int, q, v):
    """``(h⁻, h⁺)``: the room guarded joint ``k`` at ``q`` moving at ``v`` has left at each end
    of its guarded travel (module docstring; CasADi or float)."""
    T, b = guard.reaction, guard.brake[k]
    up, down = ca.fmax(v, 0.0), ca.fmax(-v, 0.0)
    room_hi = guard.hi[k] - q - v * T - up * up / (2.0 * b)
    room_lo = q - guard.lo[k] + v * T - down * down / (2.0 * b)
    return room_lo, room_hi


def guarded_lean(guard: RailGuard | None, lean, q_a, v_a):
    """The outer loop's lean ``lean`` within the supervisor's bounds (module docstring);
    ``q_a``, ``v_a`` are the actuated joints' positions and (predicted) velocities."""
    if guard is None:
        return lean
    low, high = -guard.max_lean, guard.max_lean
    for k, i in enumerate(guard.joints):
        room_lo, room_hi = stopping_room(guard, k, q_a[i], v_a[i])
        # the largest lean toward each end: +max_lean (no bound) with the band of room left,
        # falling linearly to -max_lean (a full brake) with none
        bound_hi = guard.max_lean * (1.0 - 2.0 * _share(room_hi, guard.band))
        bound_lo = guard.max_lean * (1.0 - 2.0 * _share(room_lo, guard.band))
        if guard.per_lean[k] > 0:  # a lean of +λ accelerates joint i toward its upper end
            low, high = ca.fmax(low, -bound_lo), ca.fmin(high, bound_hi)
        else:
            low, high = ca.fmax(low, -bound_hi), ca.fmin(high, bound_lo)
    # inside the interval; where the two ends disagree (no interval) the bound on +λ holds.
    # Both ends lie in [-max_lean, max_lean] (each bound does, and the outer loop's lean is
    # within its own smaller clip), so the result does too
    return ca.fmin(ca.fmax(lean, low), high)


def _share(room, band: float):
    """``clip(1 - room/band, 0, 1)``: how much of the brake the room left asks for."""
    return ca.fmin(ca.fmax(1.0 - room / band, 0.0), 1.0)
