"""What a rig feeds the controller: encoder positions, estimated velocities, measurement delay.

The tracking study feeds its controllers the exact state unless a :class:`Sensing` is given; then
each controller is wrapped so that, every period, it sees

``q̂ = res · round(q / res)``
    the positions of an encoder of resolution ``res`` per joint (m or rad; 0: exact);
``q̇̂``
    the exact velocities (``"exact"``), the backward difference ``(q̂_k - q̂_{k-1}) / dt``
    (``"difference"``) or that difference through a first-order low-pass of cut-off ``f_c``
    (``"filter"``): ``q̇̂ ← q̇̂ + α (difference - q̇̂)``, ``α = 1 - exp(-2π f_c dt)`` (the exact
    discretisation of ``1/(1 + s/(2π f_c))`` for a difference held over the period);
a pure delay of ``delay`` periods on ``[q̂; q̇̂]``.

The wrapper's state is ``[xc; q̂_{k-1}; q̇̂; buffer; started]``: on the first period
``started = 0`` and the estimator starts from the first sample (no difference spike, the buffer
filled with it), so one initial state serves every path whatever its start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import validate
from .errors import ValidationError

VELOCITY = ("exact", "difference", "filter")
SENSING_OPTIONS = ("resolution", "velocity", "cutoff", "delay")
MAX_DELAY = 1000  # periods


@dataclass(frozen=True)
class Sensing:
    """A sensing model (see the module docstring); ``Sensing()`` is the exact state."""

    resolution: tuple = ()
    velocity: str = "exact"
    cutoff: float | None = None
    delay: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.resolution, tuple) or not all(
                isinstance(r, float) and math.isfinite(r) and r >= 0 for r in self.resolution):
            raise ValidationError("sensing.resolution", f"{self.resolution!r}",
                                  "a tuple of finite floats >= 0 (m or rad per count)")
        if self.velocity not in VELOCITY:
            raise ValidationError("sensing.velocity", f"{self.velocity!r}", f"one of {VELOCITY}")
        # a design's declaration may leave the filter's cut-off to the design step (None)
        if (self.velocity != "filter" and self.cutoff is not None) or (
                self.cutoff is not None and not (math.isfinite(self.cutoff) and self.cutoff > 0)):
            raise ValidationError("sensing.cutoff", f"{self.cutoff!r} with velocity "
                                  f"{self.velocity!r}", "a cut-off > 0 Hz with 'filter' only")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) \
                or not 0 <= self.delay <= MAX_DELAY:
            raise ValidationError("sensing.delay", f"{self.delay!r}",
                                  f"an integer number of periods in [0, {MAX_DELAY}]")

    @property
    def exact(self) -> bool:
        return not any(self.resolution) and self.velocity == "exact" and self.delay == 0

    def describe(self) -> str:
        parts = []
        if any(self.resolution):
            parts.append("encoders " + ", ".join(f"{r:.3g}" for r in self.resolution))
        if self.velocity == "difference":
            parts.append("velocity by backward difference")
        elif self.velocity == "filter":
            parts.append(f"velocity by difference through a {self.cutoff:g} Hz low-pass")
        if self.delay:
            parts.append(f"{self.delay} period(s) of delay")
        return "; ".join(parts) or "exact state"


def make_sensing(n: int, options: dict | None, dt: float | None = None) -> Sensing:
    """Validate sensing options for a robot of ``n`` joints (``None``: the exact state); with
    the period ``dt`` the cut-off must be below the Nyquist rate ``0.5/dt``."""
    if options is None:
        return Sensing(resolution=(0.0,) * n)
    options = validate.check_options("sensing", options, SENSING_OPTIONS)
    resolution = validate.check_gains("sensing.resolution", options.get("resolution", [0.0] * n),
                                      n, "m or rad per count (0: exact)")
    velocity = validate.check_choice("sensing.velocity", options.get("velocity", "exact"),
                                     VELOCITY)
    cutoff = options.get("cutoff")
    if velocity == "filter":
        if cutoff is None:
            raise ValidationError("sensing.cutoff", "is missing",
                                  "the low-pass cut-off in Hz (> 0) for velocity='filter'")
        cutoff = validate.check_positive("sensing.cutoff", cutoff, "Hz")
        if dt is not None:
            check_cutoff(cutoff, dt)
    elif cutoff is not None:
        raise ValidationError("sensing.cutoff", f"{cutoff!r} without velocity='filter'",
                              "no cutoff, or velocity='filter'")
    delay = options.get("delay", 0)
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) \
            or not 0 <= delay <= MAX_DELAY:
        raise ValidationError("sensing.delay", f"{delay!r}",
                              f"an integer number of periods in [0, {MAX_DELAY}]")
    return Sensing(tuple(float(r) for r in resolution), velocity, cutoff, int(delay))


def check_cutoff(cutoff: float, dt: float) -> float:
    """A filter cut-off below the Nyquist rate of the period ``dt``."""
    if not cutoff < 0.5 / dt:
        raise ValidationError("sensing.cutoff", f"{cutoff:g} Hz is at or above the Nyquist rate "
                              f"of dt = {dt:g} s", f"a cut-off < {0.5 / dt:g} Hz")
    return cutoff


def _measure(sensing: Sensing, n: int, dt: float, aux, x):
    """The measurement of this period and the next estimator state, as MX."""
    q, dq = x[:n], x[n:]
    q_hat = ca.vertcat(*[q[i] if r == 0 else r * ca.floor(q[i] / r + 0.5)
                         for i, r in enumerate(sensing.resolution)]) \
        if any(sensing.resolution) else q
    q_prev, dq_est = aux[:n], aux[n:2 * n]
    started = aux[-1]
    difference = ca.if_else(started > 0.5, (q_hat - q_prev) / dt, ca.MX.zeros(n))
    if sensing.velocity == "exact":
        dq_hat = dq
    elif sensing.velocity == "difference":
        dq_hat = difference
    else:
        alpha = 1.0 - math.exp(-2.0 * math.pi * sensing.cutoff * dt)
        dq_hat = dq_est + alpha * (difference - dq_est)
    y = ca.vertcat(q_hat, dq_hat)
    k = sensing.delay
    buffer = aux[2 * n:2 * n + 2 * n * k]
    if k:
        filled = ca.if_else(started > 0.5, buffer, ca.repmat(y, k, 1))
        seen = filled[:2 * n]
        buffer_next = ca.vertcat(filled[2 * n:], y)
    else:
        seen, buffer_next = y, ca.MX.zeros(0, 1)
    aux_next = ca.vertcat(q_hat, dq_hat, buffer_next, ca.MX(1.0))
    return seen, aux_next


def sensed(sensing: Sensing, step: ca.Function, xc0: np.ndarray, dt: float,
           monitor: ca.Function | None = None):
    """The controller ``step`` (and ``monitor``) fed through ``sensing``.

    Returns
    -------
    step, xc0, monitor
        ``(xc', x, t) -> (xc'_next, tau_a)`` on the wrapped state (``xc`` first, so the
        controller's blocks keep their offsets), its initial state, and the wrapped monitor.
    """
    if not isinstance(sensing, Sensing):
        raise ValidationError("sensing", f"{sensing!r}", "a pjnn_sym.sensing.Sensing "
                              "(make_sensing) or None")
    nxc, nx = step.size1_in(0), step.size1_in(1)
    n = nx // 2
    if sensing.velocity == "filter" and sensing.cutoff is None:
        raise ValidationError("sensing.cutoff", "is not chosen yet",
                              "a cut-off in Hz (a design's is chosen by its build: "
                              "Build.estimator.sensing)")
    if sensing.resolution and len(sensing.resolution) != n:
        raise ValidationError("sensing.resolution", f"{list(sensing.resolution)}",
                              f"{n} values, one per joint")
    if sensing.exact:
        return step, xc0, monitor
    naux = 2 * n + 2 * n * sensing.delay + 1
    xe, x, t = ca.MX.sym("xc", nxc + naux), ca.MX.sym("x", nx), ca.MX.sym("t")
    seen, aux_next = _measure(sensing, n, dt, xe[nxc:], x)
    xc_next, tau = step(xe[:nxc], seen, t)
    wrapped = ca.Function(f"sensed_{step.name()}", [xe, x, t], [ca.vertcat(xc_next, aux_next), tau],
                          ["xc", "x", "t"], ["xc_next", "tau_a"])
    wrapped_monitor = None
    if monitor is not None:
        wrapped_monitor = ca.Function(f"sensed_{monitor.name()}", [xe, x, t],
                                      [monitor(xe[:nxc], seen, t)], ["xc", "x", "t"], ["signals"])
    return wrapped, np.concatenate([np.asarray(xc0, dtype=float).ravel(), np.zeros(naux)]), \
        wrapped_monitor
