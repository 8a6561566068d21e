"""Stage 'estimator' — the velocities of the positions-only step, from the declared encoders.

A design that declares its sensing, ``make_design(..., sensing=dict(resolution=[...]))``, gets a
generated estimator and the typed API's ``<name>_ctrl_step_q``: each period the encoder positions
``q̂`` (one count of ``resolution`` per joint) give ``q̇̂`` by a backward difference through a
first-order low-pass of cut-off ``f_c`` (:mod:`pjnn_sym.sensing`, velocity ``"filter"``), and
the controller runs on ``[q̂; q̇̂]``.

Choice of ``f_c`` (unless the design gives ``cutoff``): the filter must not take the phase margin
of the fastest loop it feeds. The fastest closed-loop mode ``λ`` of the controller is that of the
matching-error loop closed by ``k_2`` of (37), ``A_m - m̄ k_2 B Bᵀ P_m``, or of the passive
reference model (45), whichever is faster; the cut-off is the lowest that keeps the filter's lag
at ``|λ|`` within :data:`PHASE_LAG_DEG`: ``2π f_c = |λ| / tan(PHASE_LAG_DEG)``, capped at a fifth
of the sampling rate. The quantisation noise it passes is recorded too:
``σ_q̇ = (res / √12) / dt · α · √(2 / (2 - α))`` for a count error uniform and white between
samples (``α = 1 - exp(-2π f_c dt)``; the difference ``(1 - z⁻¹)`` through ``α / (1 - (1 - α) z⁻¹)``
has the squared impulse response summing to ``α² · 2 / (2 - α)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .controller import Controller, matching_loop
from .sensing import Sensing, _measure

if TYPE_CHECKING:
    from .design import Design
    from .dynamics import Dynamics

PHASE_LAG_DEG = 10.0  # the filter's phase lag at the fastest closed-loop mode
MAX_FRACTION = 0.2  # f_c <= MAX_FRACTION / dt


@dataclass(frozen=True, eq=False)
class Estimator:
    """The designed velocity estimator.

    Attributes
    ----------
    sensing : Sensing
        Encoder resolution per joint and the chosen cut-off (velocity ``"filter"``).
    rule : str
        How the cut-off was chosen.
    fastest_mode : float
        ``|λ|`` (1/s) of the fastest closed-loop mode the rule used (NaN when given).
    velocity_noise : tuple of float
        Quantisation noise RMS of ``q̇̂`` per joint (m/s or rad/s).
    step : casadi.Function
        ``(e, q) -> (e_next, x_hat)`` for encoder positions ``q`` (not quantised again);
        ``e = [q̂_prev; q̇̂; started]`` starts at zero.
    """

    sensing: Sensing
    rule: str
    fastest_mode: float
    velocity_noise: tuple
    step: ca.Function

    @property
    def ne(self) -> int:
        return self.step.size1_in(0)


def velocity_noise(resolution: float, cutoff: float, dt: float) -> float:
    """The RMS of the quantisation noise in ``q̇̂`` (module docstring)."""
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
    return resolution / math.sqrt(12.0) / dt * alpha * math.sqrt(2.0 / (2.0 - alpha))


def fastest_closed_loop_mode(controller, target) -> float:
    """``|λ|`` of the fastest mode of the k2 matching-error loop and of (45)."""
    loop = matching_loop(controller.A_m, controller.P_m, controller.m_bar, controller.config.k2)
    passive = np.array([[0.0, 1.0], [-target.k1, -target.k2]])
    return float(max(np.max(np.abs(np.linalg.eigvals(loop))),
                     np.max(np.abs(np.linalg.eigvals(passive)))))


def design_estimator(design: Design, dynamics: Dynamics, controller: Controller,
                     declared: Sensing) -> Estimator:
    """The estimator of ``controller`` (designed for ``design`` on ``dynamics``), for the
    declared encoders (``declared``, its ``cutoff`` None to choose it by the rule of the module
    docstring)."""
    dt = controller.config.dt
    n = dynamics.n
    if declared.cutoff is None:
        mode = fastest_closed_loop_mode(controller, design.reference.target)
        cutoff = min(mode / math.tan(math.radians(PHASE_LAG_DEG)) / (2.0 * math.pi),
                     MAX_FRACTION / dt)
        cutoff = float(f"{cutoff:.3g}")  # a round number, recorded in the manifest
        rule = (f"lag <= {PHASE_LAG_DEG:g} deg at the fastest closed-loop mode "
                f"|lambda| = {mode:.4g} 1/s, f_c <= {MAX_FRACTION:g}/dt")
    else:
        mode, cutoff, rule = float("nan"), declared.cutoff, "given by the design"
    sensing = Sensing(declared.resolution, "filter", cutoff, 0)
    # the generated step filters the positions it is given as they are: the encoders have
    # already quantised them (on an index offset the declared grid need not share)
    e, q = ca.MX.sym("e", 2 * n + 1), ca.MX.sym("q", n)
    x_hat, e_next = _measure(Sensing((0.0,) * n, "filter", cutoff, 0), n, dt, e,
                             ca.vertcat(q, ca.MX.zeros(n)))
    step = ca.Function(f"{design.name}_estimator_step", [e, q], [e_next, x_hat],
                       ["e", "q"], ["e_next", "x_hat"])
    noise = tuple(velocity_noise(r, cutoff, dt) for r in declared.resolution)
    return Estimator(sensing, rule, mode, noise, step)
