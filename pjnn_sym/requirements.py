"""What a design's closed loop must meet, and over which envelope it is certified.

``make_design(..., requirements=dict(...), envelope=dict(...))``; every option has a default, so
a design with a controller is always certified (:mod:`pjnn_sym.certify`) before its deployable
C is written.

Requirements (:class:`Requirements`)
    ``fall`` — the largest acceptable probability that a path fails (falls, ``|q_b| ≥
    fall_angle``, or leaves ``limits.position`` when ``travel``), as its one-sided
    Clopper–Pearson 95 % upper bound at every point of the envelope (default 0.01);
    ``rms`` — the largest acceptable 95th percentile of the passive joint's tracking RMS over
    ``window`` (rad or m; default: not required), checked on a distribution-free upper 95 %
    confidence bound of that percentile (an order statistic of every path's RMS, a fallen
    path's counting as infinite, :func:`quantile_upper_bound`; it needs 59 paths per point); ``effort`` — the largest acceptable peak
    ``|τ|`` per actuated joint (default: not required beyond the actuator limits, which the
    controller never exceeds); ``travel`` — a path that leaves ``limits.position`` has failed
    (default True); ``fit`` — the largest acceptable held-out relative RMS of the HONN's offline
    fits (default 0.1); ``horizon`` and ``window`` — seconds after ``t0`` (default: 20 s, and
    the window from a quarter to 0.9 of it);
    ``fall_angle`` — ``|q_b|`` at which a path has fallen (default 0.5); ``long_horizon`` and
    ``long_paths`` — the long run: the first ``long_paths`` paths of every point (default 10;
    0: none) continued to ``long_horizon`` s (default 120, or twice a longer ``horizon``; none
    where that would pass 3600 s), each of which must stand, stay on its travel and keep the
    passive joint's RMS over its last minute within ``rms``.

Envelope (:class:`Envelope`)
    ``mismatch`` — plant specs in the language of ``pjnn-sym simulate --mismatch``
    (default :func:`corners`: the nominal robot, the corners of the box in which every link's
    mass (±10 %) and every revolute link's length (±5 %) vary independently, and
    ``interior`` seeded random points inside it); ``interior`` — how many (default 4);
    ``noise_scale`` — multiples of the design's noise gains (default 1 and 2);
    ``sensing`` — run the design's declared encoders and velocity estimator, as ``ctrl_step_q``
    does (default True where the design declares them); the rig (:mod:`pjnn_sym.rig`):
    ``lag``, ``viscous``, ``coulomb``, ``delay`` (periods of measurement delay, default 1),
    ``jitter``; ``start`` — the passive joint's initial position (default 0.05); ``paths`` —
    per point (default: the fewest for which no failure bounds the probability below ``fall``);
    ``seed``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import validate
from .errors import ValidationError
from .rig import RIG_OPTIONS, Rig, make_rig
from .robot import Robot

REQUIREMENT_OPTIONS = ("fall", "rms", "effort", "travel", "fit", "horizon", "window",
                       "fall_angle", "long_horizon", "long_paths")
ENVELOPE_OPTIONS = ("mismatch", "interior", "noise_scale", "sensing", "start", "paths",
                    "seed") + RIG_OPTIONS
MASS_RANGE, LENGTH_RANGE = 10.0, 5.0  # % of the default envelope's box
DEFAULT_INTERIOR = 4  # random points inside the box, besides its corners
RMS_BOUND_PATHS = 59  # the fewest paths whose largest RMS bounds the p95 at 95 % (0.95^59 < 0.05)
FULL_FACTORIAL = 4  # parameters up to which every corner is run; beyond, a 16-run fraction
CONFIDENCE = 0.95
MAX_PATHS = 10 ** 6
DEFAULT_HORIZON = 20.0  # s of each certificate path
LONG_HORIZON = 120.0  # s of each long-run path
LONG_PATHS = 10  # long-run paths per point
MAX_LONG_HORIZON = 3600.0  # s
MAX_LONG_PATHS = 10 ** 4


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
    long_horizon: float = LONG_HORIZON
    long_paths: int = LONG_PATHS

    def as_dict(self) -> dict:
        return {"fall": self.fall, "rms": self.rms,
                "effort": None if self.effort is None else list(self.effort),
                "travel": self.travel, "fit": self.fit, "horizon": self.horizon,
                "window": None if self.window is None else list(self.window),
                "fall_angle": self.fall_angle, "confidence": CONFIDENCE,
                "long_horizon": self.long_horizon, "long_paths": self.long_paths}


@dataclass(frozen=True)
class Envelope:
    mismatch: tuple
    rig: Rig
    noise_scale: tuple = (1.0, 2.0)
    sensing: bool = True
    start: float = 0.05
    paths: int | None = None
    seed: int = 0
    box: str = ""  # how the default mismatch list was made ("" for a list given)

    @property
    def delay(self) -> int:
        return self.rig.delay

    def as_dict(self) -> dict:
        return {"mismatch": list(self.mismatch), "box": self.box,
                "noise_scale": list(self.noise_scale), "sensing": self.sensing,
                "rig": self.rig.as_dict(), "start": self.start, "paths": self.paths,
                "seed": self.seed}


def paths_for(fall: float) -> int:
    """The fewest paths for which none failing bounds the failure probability below ``fall``
    at 95 %: ``ceil(ln 0.05 / ln(1 - fall))`` (299 for 0.01)."""
    return int(math.ceil(math.log(1.0 - CONFIDENCE) / math.log(1.0 - fall)))


# generators of the 2^(k-4) fraction for k = 5 ... 8 parameters (resolution IV: no main effect
# is aliased with another or with a two-parameter interaction; Box, Hunter & Hunter, table 12.15)
FRACTION_GENERATORS = ((0, 1, 2), (1, 2, 3), (0, 2, 3), (0, 1, 3))
MAX_BOX_PARAMETERS = 4 + len(FRACTION_GENERATORS)


def box_parameters(robot: Robot) -> list[str]:
    """The default envelope's box: every link's mass and every revolute link's length (a
    prismatic joint's link has no length the dynamics see: it slides along its axis)."""
    return [f"{j}.mass" for j in robot.joint_names] + \
        [f"{link.name}.length" for link in robot.links if link.is_revolute]


def _corner_signs(k: int) -> np.ndarray:
    """±1 rows: every corner of a k-box (k <= FULL_FACTORIAL), else the 16 runs of the
    resolution-IV fraction (FRACTION_GENERATORS)."""
    full = np.array([[1 - 2 * ((row >> (m - 1 - j)) & 1) for j in range(m)]
                     for m in [min(k, FULL_FACTORIAL)] for row in range(2 ** m)], dtype=int)
    if k <= FULL_FACTORIAL:
        return full
    extra = [np.prod(full[:, list(g)], axis=1) for g in FRACTION_GENERATORS[:k - FULL_FACTORIAL]]
    return np.column_stack([full] + extra)


def corners(robot: Robot, mass: float = MASS_RANGE, length: float = LENGTH_RANGE,
            interior: int = DEFAULT_INTERIOR, seed: int = 0) -> tuple[tuple[str, ...], str]:
    """The default envelope's plants and a line saying what they are: the nominal robot; the
    corners of the box in which every link's mass varies by ±``mass`` % and every revolute
    link's length by ±``length`` %, independently (all of them up to :data:`FULL_FACTORIAL`
    parameters, beyond that the 16 corners of a resolution-IV fraction); and ``interior``
    points drawn uniformly inside the box (numpy PCG64 of ``seed``)."""
    names = box_parameters(robot)
    if len(names) > MAX_BOX_PARAMETERS:
        raise ValidationError("envelope.mismatch", f"the default box has {len(names)} "
                              f"parameters ({', '.join(names)})", "a list of plant specs "
                              f"(the default box takes at most {MAX_BOX_PARAMETERS})")
    span = np.array([mass if key.endswith(".mass") else length for key in names])

    def spec(values) -> str:
        return ",".join(f"{key}={v:+.4g}%" for key, v in zip(names, values))

    signs = _corner_signs(len(names))
    specs = ["nominal"] + [spec(row * span) for row in signs]
    rng = np.random.default_rng(seed)
    specs += [spec(np.round(rng.uniform(-1.0, 1.0, len(names)) * span, 2))
              for _ in range(interior)]
    kind = "every corner" if len(names) <= FULL_FACTORIAL else \
        f"{len(signs)} corners of a resolution-IV fraction"
    box = (f"the nominal robot, {kind} of the box {', '.join(names)} (mass ±{mass:g} %, length "
           f"±{length:g} %, independently) and {interior} random interior points (seed {seed})")
    return tuple(specs), box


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
    shortest = horizon if horizon is not None else DEFAULT_HORIZON
    # the default long run: 120 s, or twice a longer horizon; none where that passes the cap
    default = min(max(LONG_HORIZON, 2.0 * shortest), MAX_LONG_HORIZON)
    long_horizon = validate.check_positive("requirements.long_horizon",
                                           o.get("long_horizon", default), "s")
    long_paths = o.get("long_paths", LONG_PATHS if default > shortest or "long_horizon" in o
                       else 0)
    if isinstance(long_paths, bool) or not isinstance(long_paths, (int, np.integer)) \
            or not 0 <= long_paths <= MAX_LONG_PATHS:
        raise ValidationError("requirements.long_paths", f"{long_paths!r}",
                              f"an integer in [0, {MAX_LONG_PATHS}] (0: no long run)")
    long_paths = int(long_paths)
    if long_paths and not shortest < long_horizon <= MAX_LONG_HORIZON:
        raise ValidationError("requirements.long_horizon", f"{long_horizon!r} s",
                              f"a run longer than the certificate's horizon {shortest:g} s and "
                              f"at most {MAX_LONG_HORIZON:g} s (or long_paths = 0)")
    return Requirements(fall, rms, effort, travel, fit, horizon, window, fall_angle,
                        float(long_horizon), long_paths)


def make_envelope(robot: Robot, options: Mapping | None) -> Envelope:
    """Validate ``make_design(..., envelope=...)`` (the mismatch specs are parsed here, so a
    bad one is refused with the design)."""
    from .study import parse_mismatch

    o = validate.check_options("envelope", {} if options is None else options, ENVELOPE_OPTIONS)
    mismatch = o.get("mismatch")
    interior = o.get("interior", DEFAULT_INTERIOR)
    if isinstance(interior, bool) or not isinstance(interior, int) or not 0 <= interior <= 64:
        raise ValidationError("envelope.interior", f"{interior!r}", "an integer in [0, 64]")
    box = ""
    if mismatch is None:
        mismatch, box = corners(robot, interior=interior)
    elif "interior" in o:
        raise ValidationError("envelope.interior", "is given with a mismatch list",
                              "interior points of the default box only (or add them to the "
                              "list)")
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
    rig = make_rig(robot, o)
    start = validate.check_real("envelope.start", o.get("start", 0.05))
    paths = o.get("paths")
    if paths is not None and (isinstance(paths, bool) or not isinstance(paths, int)
                              or not 1 <= paths <= MAX_PATHS):
        raise ValidationError("envelope.paths", f"{paths!r}", f"an integer in [1, {MAX_PATHS}]")
    seed = o.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise ValidationError("envelope.seed", f"{seed!r}", "an integer in [0, 2^63)")
    return Envelope(tuple(specs), rig, scales, sensing, start, paths, seed, box)


def quantile_upper_bound(values: np.ndarray, quantile: float = 0.95,
                         confidence: float = CONFIDENCE) -> tuple[float, int]:
    """A distribution-free upper confidence bound of the ``quantile`` of the distribution the
    ``values`` are drawn from: the ``r``-th smallest value, ``r`` the smallest rank with
    ``P(Binomial(n, quantile) < r) >= confidence`` (the order-statistic bound; scipy's binomial
    CDF). Returns ``(bound, r)``; ``(inf, n + 1)`` when ``n`` values cannot bound it (fewer
    than 59 for the 95th percentile at 95 %)."""
    from scipy.stats import binom

    values = np.sort(np.asarray(values, dtype=float))
    n = values.size
    ranks = np.arange(1, n + 1)
    ok = np.nonzero(binom.cdf(ranks - 1, n, quantile) >= confidence)[0]
    if ok.size == 0:
        return float("inf"), n + 1
    r = int(ranks[ok[0]])
    return float(values[r - 1]), r
