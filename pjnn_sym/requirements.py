"""What a design's closed loop must meet, and over which envelope it is certified.

``make_design(..., requirements=dict(...), envelope=dict(...))``; every option has a default, so
a design with a controller is always certified (:mod:`pjnn_sym.certify`) before its deployable
C is written.

Requirements (:class:`Requirements`)
    ``fall`` — the largest acceptable probability that a path fails (falls, ``|q_b| ≥
    fall_angle``, or leaves ``limits.position`` when ``travel``), as its one-sided
    Clopper–Pearson 95 % upper bound at every point of the envelope (default 0.01);
    ``rms`` — the largest acceptable 95th percentile of the passive joint's tracking RMS over
    ``window`` (rad or m; default: not required); ``effort`` — the largest acceptable peak
    ``|τ|`` per actuated joint (default: not required beyond the actuator limits, which the
    controller never exceeds); ``travel`` — a path that leaves ``limits.position`` has failed
    (default True); ``fit`` — the largest acceptable held-out relative RMS of the HONN's offline
    fits (default 0.1); ``horizon`` and ``window`` — seconds after ``t0`` (default: 20 s or the
    controller's time range if shorter, and the window from a quarter to 0.9 of it);
    ``fall_angle`` — ``|q_b|`` at which a path has fallen (default 0.5).

Envelope (:class:`Envelope`)
    ``mismatch`` — plant specs in the language of ``pjnn-sym simulate --mismatch``
    (default: the nominal robot and the four corners of every link's mass ±10 % and length
    ±5 %); ``noise_scale`` — multiples of the design's noise gains (default 1 and 2);
    ``sensing`` — run the design's declared encoders and velocity estimator, as ``ctrl_step_q``
    does (default True where the design declares them); ``delay`` — periods of measurement delay
    (default 1); ``start`` — the passive joint's initial position (default 0.05); ``paths`` —
    per point (default: the fewest for which no failure bounds the probability below ``fall``);
    ``seed``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from . import validate
from .errors import ValidationError
from .robot import Robot

REQUIREMENT_OPTIONS = ("fall", "rms", "effort", "travel", "fit", "horizon", "window",
                       "fall_angle")
ENVELOPE_OPTIONS = ("mismatch", "noise_scale", "sensing", "delay", "start", "paths", "seed")
CONFIDENCE = 0.95
MAX_PATHS = 10 ** 6


@dataclass(frozen=True)
class Requirements:
    fall: float = 0.01
    rms: float | None = None
    effort: tuple | None = None
    travel: bool = True
    fit: float = 0.1
    horizon: float | None = None
    window: tuple | None = None
    fall_angle: float = 0.5

    def as_dict(self) -> dict:
        return {"fall": self.fall, "rms": self.rms,
                "effort": None if self.effort is None else list(self.effort),
                "travel": self.travel, "fit": self.fit, "horizon": self.horizon,
                "window": None if self.window is None else list(self.window),
                "fall_angle": self.fall_angle, "confidence": CONFIDENCE}


@dataclass(frozen=True)
class Envelope:
    mismatch: tuple
    noise_scale: tuple = (1.0, 2.0)
    sensing: bool = True
    delay: int = 1
    start: float = 0.05
    paths: int | None = None
    seed: int = 0

    def as_dict(self) -> dict:
        return {"mismatch": list(self.mismatch), "noise_scale": list(self.noise_scale),
                "sensing": self.sensing, "delay_periods": self.delay, "start": self.start,
                "paths": self.paths, "seed": self.seed}


def paths_for(fall: float) -> int:
    """The fewest paths for which none failing bounds the failure probability below ``fall``
    at 95 %: ``ceil(ln 0.05 / ln(1 - fall))`` (299 for 0.01)."""
    return int(math.ceil(math.log(1.0 - CONFIDENCE) / math.log(1.0 - fall)))


def corners(robot: Robot, mass: float = 10.0, length: float = 5.0) -> tuple[str, ...]:
    """The nominal robot and the four corners of every link's mass ±``mass`` % and length
    ±``length`` % (all links together)."""
    specs = ["nominal"]
    for m in (mass, -mass):
        for ell in (length, -length):
            specs.append(",".join([f"{j}.mass={m:+g}%" for j in robot.joint_names]
                                  + [f"{j}.length={ell:+g}%" for j in robot.joint_names]))
    return tuple(specs)


def make_requirements(robot: Robot, options: Mapping | None) -> Requirements:
    """Validate ``make_design(..., requirements=...)``."""
    o = validate.check_options("requirements", {} if options is None else options,
                               REQUIREMENT_OPTIONS)
    fall = validate.check_positive("requirements.fall", o.get("fall", 0.01))
    if not fall < 1.0:
        raise ValidationError("requirements.fall", f"{fall!r}", "a probability in (0, 1)")
    rms = o.get("rms")
    if rms is not None:
        rms = validate.check_positive("requirements.rms", rms, "rad or m")
    effort = o.get("effort")
    if effort is not None:
        values = validate.check_array("requirements.effort", effort, (robot.n - 1,))
        if not (values > 0).all():
            raise ValidationError("requirements.effort", f"{values.tolist()}",
                                  f"{robot.n - 1} peak efforts > 0 (N or N m), one per "
                                  "actuated joint")
        effort = tuple(values.tolist())
    travel = validate.check_bool("requirements.travel", o.get("travel", True))
    fit = validate.check_positive("requirements.fit", o.get("fit", 0.1))
    horizon = o.get("horizon")
    if horizon is not None:
        horizon = validate.check_positive("requirements.horizon", horizon, "s")
    window = o.get("window")
    if window is not None:
        if not isinstance(window, (tuple, list)) or len(window) != 2:
            raise ValidationError("requirements.window", f"{window!r}", "(start, end) in s")
        window = tuple(validate.check_real("requirements.window", v) for v in window)
        if not 0.0 <= window[0] < window[1] or (horizon is not None and window[1] > horizon):
            raise ValidationError("requirements.window", f"{window!r}",
                                  "0 <= start < end <= horizon (s after t0)")
    fall_angle = validate.check_positive("requirements.fall_angle", o.get("fall_angle", 0.5))
    return Requirements(fall, rms, effort, travel, fit, horizon, window, fall_angle)


def make_envelope(robot: Robot, options: Mapping | None) -> Envelope:
    """Validate ``make_design(..., envelope=...)`` (the mismatch specs are parsed here, so a
    bad one is refused with the design)."""
    from .study import parse_mismatch

    o = validate.check_options("envelope", {} if options is None else options, ENVELOPE_OPTIONS)
    mismatch = o.get("mismatch")
    if mismatch is None:
        mismatch = corners(robot)
    if isinstance(mismatch, str) or not isinstance(mismatch, (tuple, list)) or not mismatch:
        raise ValidationError("envelope.mismatch", f"{mismatch!r}",
                              "a list of plant specs ('nominal' or LINK.mass=±P%,...)")
    specs = []
    for spec in mismatch:
        if not isinstance(spec, str):
            raise ValidationError("envelope.mismatch", f"{spec!r}", "plant specs as strings")
        spec = spec.strip() or "nominal"
        if spec != "nominal":
            parse_mismatch(spec, robot)
        specs.append(spec)
    if len(set(specs)) != len(specs):
        raise ValidationError("envelope.mismatch", f"{specs} repeats a plant", "distinct specs")
    scales = o.get("noise_scale", (1.0, 2.0))
    if not isinstance(scales, (tuple, list)) or not scales:
        raise ValidationError("envelope.noise_scale", f"{scales!r}",
                              "one or more multiples >= 0 of the design's noise gains")
    scales = tuple(validate.check_real("envelope.noise_scale", s) for s in scales)
    if any(s < 0 for s in scales) or len(set(scales)) != len(scales):
        raise ValidationError("envelope.noise_scale", f"{list(scales)}",
                              "distinct multiples >= 0")
    sensing = validate.check_bool("envelope.sensing", o.get("sensing", True))
    delay = o.get("delay", 1)
    if isinstance(delay, bool) or not isinstance(delay, int) or not 0 <= delay <= 1000:
        raise ValidationError("envelope.delay", f"{delay!r}", "an integer in [0, 1000] periods")
    start = validate.check_real("envelope.start", o.get("start", 0.05))
    paths = o.get("paths")
    if paths is not None and (isinstance(paths, bool) or not isinstance(paths, int)
                              or not 1 <= paths <= MAX_PATHS):
        raise ValidationError("envelope.paths", f"{paths!r}", f"an integer in [1, {MAX_PATHS}]")
    seed = o.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise ValidationError("envelope.seed", f"{seed!r}", "an integer in [0, 2^63)")
    return Envelope(tuple(specs), scales, sensing, delay, start, paths, seed)
