"""What every rig has and the designed model does not: the rig a closed loop is run and
certified on.

``make_design(..., envelope=dict(lag=..., viscous=..., coulomb=..., delay=..., jitter=...))``
declares it (:func:`make_rig`; every option has a default), and campaigns take it as
``CampaignSpec(rig=...)``. The controller is designed on the Lagrangian model; the rig adds

``lag``
    a first-order actuator lag per actuated joint, time constant ``T`` (s; default 0): the
    plant sees ``τ_act`` with ``T τ̇_act = τ - τ_act``, discretised exactly for the held command
    over the nominal period, ``τ_act += (1 - exp(-dt/T)) (τ - τ_act)``, and applied over the
    next period (:func:`pjnn_sym.runner.run_block`);
``viscous``, ``coulomb``
    joint friction ``b q̇ + τ_c tanh(q̇ / v_s)`` per joint (N·s/m or N·m·s/rad, N or N·m;
    default the links' ``damping`` and ``friction``, a URDF's ``<dynamics>``), in the
    parametric plant (:func:`pjnn_sym.sde.parametric_plant_step`);
``delay``
    periods of measurement delay (default 1);
``jitter``
    sample-time jitter: each period lasts ``dt (1 + jitter (2u - 1))``, ``u`` uniform (default
    0; the controller still assumes ``dt``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import validate
from .errors import ValidationError
from .robot import Robot

RIG_OPTIONS = ("lag", "viscous", "coulomb", "delay", "jitter")
MAX_LAG = 1.0  # s: a longer actuator time constant is not an actuator a 1 kHz loop drives
MAX_JITTER = 0.5


@dataclass(frozen=True)
class Rig:
    """A validated rig (module docstring); tuples in joint order."""

    lag: tuple  # s, per actuated joint
    viscous: tuple  # per joint
    coulomb: tuple  # per joint
    delay: int = 1
    jitter: float = 0.0

    def as_dict(self) -> dict:
        return {"lag": list(self.lag), "viscous": list(self.viscous),
                "coulomb": list(self.coulomb), "delay_periods": self.delay,
                "jitter": self.jitter}

    def describe(self, robot: Robot) -> str:
        """One line: what the rig adds to the model."""
        names = robot.joint_names
        parts = [f"{joint} lag {lag * 1e3:g} ms" for joint, lag in zip(names, self.lag) if lag]
        parts += [f"{joint} friction {c:g} + {v:g}·speed" for joint, v, c in
                  zip(names, self.viscous, self.coulomb) if v or c]
        parts.append(f"{self.delay} period(s) of measurement delay")
        if self.jitter:
            parts.append(f"sample-time jitter ±{self.jitter:.0%} of dt")
        return ", ".join(parts)


def ideal_rig(robot: Robot, delay: int = 0) -> Rig:
    """No lag, no friction, no jitter."""
    return Rig((0.0,) * (robot.n - 1), (0.0,) * robot.n, (0.0,) * robot.n, delay, 0.0)


def _per_joint(name: str, value: object, count: int, names: tuple, unit: str) -> tuple:
    values = validate.check_array(name, value, (count,))
    if not np.all(values >= 0.0):
        raise ValidationError(name, f"{values.tolist()} has a negative entry",
                              f"{count} values >= 0 ({unit}), one per joint "
                              f"({', '.join(names)})")
    return tuple(float(v) for v in values)


def make_rig(robot: Robot, options: Mapping, prefix: str = "envelope.") -> Rig:
    """The rig of ``options`` (the rig keys of ``envelope=``; see the module docstring), with
    the defaults: no lag, the links' own friction, one period of delay, no jitter. Errors name
    ``prefix`` and the option (``--lag`` for the command line's)."""
    from .runner import check_delay

    n = robot.n
    names = robot.joint_names
    lag = _per_joint(f"{prefix}lag", options.get("lag", (0.0,) * (n - 1)), n - 1, names[:-1],
                     "s")
    if max(lag) > MAX_LAG:
        raise ValidationError(f"{prefix}lag", f"{list(lag)} s", f"time constants in [0, "
                              f"{MAX_LAG:g}] s, one per actuated joint")
    viscous = _per_joint(f"{prefix}viscous", options.get(
        "viscous", tuple(link.damping for link in robot.links)), n, names, "N s/m or N m s/rad")
    coulomb = _per_joint(f"{prefix}coulomb", options.get(
        "coulomb", tuple(link.friction for link in robot.links)), n, names, "N or N m")
    delay = check_delay(f"{prefix}delay", options.get("delay", 1))
    jitter = validate.check_real(f"{prefix}jitter", options.get("jitter", 0.0))
    if not 0.0 <= jitter < MAX_JITTER:
        raise ValidationError(f"{prefix}jitter", f"{jitter!r}",
                              f"a fraction of dt in [0, {MAX_JITTER:g})")
    return Rig(lag, viscous, coulomb, delay, jitter)
