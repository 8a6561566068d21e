"""The tracking study: the designed controller on a mis-modelled, noisy robot, over Monte Carlo
seeds, side by side with its peers in the same run (same plant, same noise paths).

Controllers compared (:data:`CONTROLLERS`):

* ``honn`` — the design's HONN controller, weights fitted offline (the shipped setting);
* ``honn_zero`` — the same laws from zero initial weights (the paper's start; the paper's
  own laws are the design ``cart_pendulum_paper``);
* ``model`` — the ideal model-based controller: (23) with (26)–(27) and ``v*`` of the *true*
  plant (an oracle: no user has the true plant);
* ``nominal`` — the same on the design's *nominal* model: what a user without adaptation deploys;
* ``lqr`` — an infinite-horizon LQR on the nominal robot linearised at upright, tracking the
  same plan with its feedforward (:func:`~pjnn_sym.peers.infinite_horizon_lqr`).

The ablation variants of :data:`ABLATIONS` switch one part of the HONN controller off.
Every controller is clipped at the design's actuator limits. For the adaptive controllers the
distance of the learned gains from the true plant's ideal gains is measured once a second
(:mod:`pjnn_sym.learning`).

Metrics per path: pole tracking RMS over the window, the effort's RMS and the RMS of its rate
over the window, peak ``|q_b|`` and ``|τ|``, whether and
when the passive joint fell (``|q_b| ≥ fall_angle`` or a non-finite state), and the settling time
of the matching error ``e`` of (33): the first time after which ``‖e‖_{P_m} = sqrt(eᵀ P_m e)``
stays below ``band`` up to the end of the window. Under noise ``e`` cannot stay at 0 (the noise
enters (34) directly), so finite-time attractiveness is measured to a band, stated with it.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

import numpy as np

from . import validate
from .controller import design_controller
from .dynamics import derive
from .errors import ValidationError
from .evaluate import buffered
from .learning import learning_error
from .partition import partition
from .plan import rig_start
from .peers import infinite_horizon_lqr, model_based
from .robot import Robot
from .sde import plant_step
from .sensing import Sensing, sensed
from .simulate import Paths, simulate
from .stages import Build

CONTROLLERS = {
    "honn": "HONN, the design's initial weights",
    "honn_zero": "HONN, zero initial weights, the design's laws",
    "model": "ideal model-based on the true plant (oracle): (23), (26)-(27), v*",
    "nominal": "model-based on the nominal model (no adaptation): (23), (26)-(27), v*",
    "lqr": "discrete infinite-horizon LQR at the plan start + plan feedforward",
}
# the ablation of the design's HONN controller: each variant switches one part off
# (``pjnn-sym simulate --ablation``); the changes are ControllerConfig fields
ABLATIONS = {
    "no_36": ("HONN without (36) (Γ_K = Γ_L = Γ_T = Γ_G = 0)",
              {"gamma": dict(K=0.0, L=0.0, T=0.0, G=0.0)}),
    "no_50": ("HONN without (50) (Γ_v = 0)", {"gamma": dict(v=0.0)}),
    "no_laws": ("HONN without (36) and (50): the initial weights, fixed",
                {"gamma": dict(K=0.0, L=0.0, T=0.0, G=0.0, v=0.0)}),
    "no_tau_r": ("HONN without the robust term (37) (k_r = k_2 = k_3 = 0)",
                 {"k_r": 0.0, "k2": 0.0, "k3": 0.0}),
    "no_k2": ("HONN without the k_2 term of (37)", {"k2": 0.0}),
}
ADAPTIVE = ("honn", "honn_zero") + tuple(ABLATIONS)
SNAPSHOT_PERIOD = 1.0  # s between the controller-state snapshots of the learning measurement
MISMATCH_KEYS = ("mass", "length")
# the LQR peer's weights, per actuated position, passive position, velocity, and effort: the best
# pole RMS with |F| < 100 N over a sweep of six weightings (diag(1,100,1,1)/1 …
# diag(1e3,1e6,10,10)/1e-3) on the cart-pendulum study's plant and noise, 4 seeds
LQR_PEER_WEIGHTS = {"q_a": 100.0, "q_b": 1.0e4, "dq": 10.0, "effort": 0.01}


def lqr_peer_weights(n: int, weights: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``Q = diag(q_a…, q_b, dq…)`` and ``R = effort I`` of the LQR peer for ``n`` joints, from
    ``weights`` (keys of :data:`LQR_PEER_WEIGHTS`, each > 0; default: those)."""
    w = LQR_PEER_WEIGHTS if weights is None else weights
    Q = np.diag([w["q_a"]] * (n - 1) + [w["q_b"]] + [w["dq"]] * n)
    return Q, w["effort"] * np.eye(n - 1)


def parse_mismatch(text: str, robot: Robot) -> tuple[tuple[str, float], ...]:
    """``"cart.mass=+20%,pole.mass=+15%,pole.length=-5%"`` → ``(("cart.mass", 0.2), …)``.

    ``LINK.mass`` scales the link's mass and inertia; ``LINK.length`` scales its centre of mass,
    its inertia (by the square) and the origin of the next joint, as for a rod.
    """
    valid = ("comma-separated LINK.mass=±P% or LINK.length=±P% with LINK among "
             + ", ".join(robot.joint_names))
    if not text.strip():
        return ()
    out = []
    for item in text.split(","):
        match = re.fullmatch(r"\s*(\w+)\.(\w+)\s*=\s*([+-]?\d+(?:\.\d*)?)\s*%\s*", item)
        if not match or match.group(1) not in robot.joint_names \
                or match.group(2) not in MISMATCH_KEYS:
            raise ValidationError("--mismatch", f"{item.strip()!r}", valid)
        relative = float(match.group(3)) / 100.0
        if relative <= -1.0:
            raise ValidationError("--mismatch", f"{item.strip()!r} makes a size <= 0",
                                  "changes above -100%")
        out.append((f"{match.group(1)}.{match.group(2)}", relative))
    return tuple(out)


def perturbed_robot(robot: Robot, mismatch: tuple[tuple[str, float], ...]) -> Robot:
    """The robot with the relative changes of :func:`parse_mismatch` applied."""
    links = list(robot.links)
    for key, relative in mismatch:
        link_name, what = key.split(".")
        i = robot.joint_names.index(link_name)
        link, factor = links[i], 1.0 + relative
        if what == "mass":
            links[i] = dataclasses.replace(link, mass=link.mass * factor,
                                           inertia=tuple(map(tuple, np.array(link.inertia) * factor)))
        else:
            links[i] = dataclasses.replace(
                link, com=tuple(np.array(link.com) * factor),
                inertia=tuple(map(tuple, np.array(link.inertia) * factor ** 2)))
            if i + 1 < len(links):
                child = links[i + 1]
                links[i + 1] = dataclasses.replace(
                    child, origin_xyz=tuple(np.array(child.origin_xyz) * factor))
    return Robot(robot.name, tuple(links), gravity=robot.gravity)


def check_noise(noise, n: int) -> tuple:
    """Noise gains: one value >= 0 per joint."""
    return tuple(validate.check_gains("--noise", noise, n, "N/√s or N·m/√s").tolist())


MAX_STUDY_PATHS = 1000  # paths per controller: the study records every trajectory in memory


@dataclass(frozen=True)
class Scenario:
    """One tracking study: plant mismatch, noise, seeds, passive-joint starts, horizon."""

    mismatch: tuple = ()
    noise: tuple | None = None  # None: the design's noise gains
    seeds: int = 20
    starts: tuple = (0.0, 0.05)
    t_end: float = 20.0
    window: tuple = (5.0, 18.0)
    fall_angle: float = 0.5
    band: float = 2.5e-3
    controllers: tuple = tuple(CONTROLLERS)
    lqr_weights: dict | None = None  # the LQR peer's weights (None: LQR_PEER_WEIGHTS)
    sensing: Sensing | None = None  # what the controllers see (None: the exact state)
    first_seed: int = 0  # the paths use seeds first_seed … first_seed + seeds - 1

    def __post_init__(self) -> None:
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) \
                or not 1 <= self.seeds <= MAX_STUDY_PATHS:
            raise ValidationError("--seeds", f"{self.seeds!r}", f"an integer in [1, "
                                  f"{MAX_STUDY_PATHS}] (pjnn-sym campaign runs larger Monte Carlo)")
        if isinstance(self.starts, tuple) and self.seeds * len(self.starts) > MAX_STUDY_PATHS:
            raise ValidationError("--starts", f"{len(self.starts)} starts x {self.seeds} seeds",
                                  f"at most {MAX_STUDY_PATHS} paths per controller: the study "
                                  "keeps every trajectory (pjnn-sym campaign keeps metrics only)")
        validate.check_positive("--t-end", self.t_end, "s")
        lo, hi = self.window
        if not 0.0 <= lo < hi <= self.t_end:
            raise ValidationError("window", f"{self.window!r}", f"0 <= start < end <= t_end = "
                                  f"{self.t_end} s (seconds after the design's t0)")
        validate.check_positive("fall_angle", self.fall_angle)
        validate.check_positive("band", self.band)
        if not self.starts or not all(abs(validate.check_real("--starts", v)) < self.fall_angle
                                      for v in self.starts):
            raise ValidationError("--starts", f"{self.starts!r}",
                                  f"one or more passive-joint starts with |q_b| < {self.fall_angle}")
        if isinstance(self.first_seed, bool) or not isinstance(self.first_seed, int) \
                or self.first_seed < 0:
            raise ValidationError("first_seed", f"{self.first_seed!r}", "an integer >= 0")
        if self.sensing is not None and not isinstance(self.sensing, Sensing):
            raise ValidationError("sensing", f"{self.sensing!r}",
                                  "None or a Sensing (pjnn_sym.sensing.make_sensing)")
        if self.lqr_weights is not None:
            weights = validate.check_options("lqr_weights", self.lqr_weights, LQR_PEER_WEIGHTS)
            for key in LQR_PEER_WEIGHTS:
                if key not in weights:
                    raise ValidationError(f"lqr_weights.{key}", "is missing",
                                          f"all of {list(LQR_PEER_WEIGHTS)}, each > 0")
                validate.check_positive(f"lqr_weights.{key}", weights[key])
        unknown = [c for c in self.controllers if c not in CONTROLLERS and c not in ABLATIONS]
        if unknown or not self.controllers:
            raise ValidationError("controllers", f"{list(self.controllers)}",
                                  f"one or more of {list(CONTROLLERS) + list(ABLATIONS)}")


@dataclass(frozen=True)
class Metrics:
    """Per-path figures of one controller (arrays over the paths)."""

    rms: np.ndarray
    peak_angle: np.ndarray
    peak_force: np.ndarray
    fell_at: np.ndarray  # NaN where it did not fall
    force_rms: np.ndarray  # RMS effort over the window
    force_rate: np.ndarray  # RMS of the effort's rate dτ/dt over the window
    settling: np.ndarray | None  # NaN where e never settled into the band
    peak_e: np.ndarray | None
    plateau: np.ndarray | None = None  # median ‖e‖_Pm over the last half of the window
    t0: float = 0.0
    travel: np.ndarray | None = None  # (paths, n-1, 2): min and max of each actuated joint
    left_limits: np.ndarray | None = None  # bool per path: some joint left limits.position

    def summary(self) -> dict:
        stood = np.isnan(self.fell_at)
        rms = self.rms[stood]
        out = {"paths": int(self.rms.size), "fell": int((~stood).sum()),
               "rms_mean": float(np.mean(rms)) if rms.size else float("nan"),
               "rms_p5": float(np.percentile(rms, 5)) if rms.size else float("nan"),
               "rms_p95": float(np.percentile(rms, 95)) if rms.size else float("nan"),
               "rms_max": float(np.max(rms)) if rms.size else float("nan"),
               "peak_angle": float(np.max(self.peak_angle[stood])) if rms.size else float("nan"),
               "peak_force": float(np.max(self.peak_force[stood])) if rms.size else float("nan"),
               "force_rms": float(np.median(self.force_rms[stood])) if rms.size else float("nan"),
               "force_rate": float(np.median(self.force_rate[stood])) if rms.size
               else float("nan"),
               "first_fall": float(np.nanmin(self.fell_at)) if (~stood).any() else None}
        if self.travel is not None and rms.size:  # over the paths that stood
            out["travel_min"] = np.min(self.travel[stood, :, 0], axis=0).tolist()
            out["travel_max"] = np.max(self.travel[stood, :, 1], axis=0).tolist()
        if self.left_limits is not None:
            out["left_limits"] = int(self.left_limits.sum())
        if self.settling is not None and rms.size:
            settled = self.settling[stood]
            ok = settled[~np.isnan(settled)]
            out.update(settled=int(ok.size), t0=self.t0,
                       plateau=float(np.median(self.plateau[stood])),
                       settling_median=float(np.median(ok)) if ok.size else float("nan"),
                       settling_p5=float(np.percentile(ok, 5)) if ok.size else float("nan"),
                       settling_p95=float(np.percentile(ok, 95)) if ok.size else float("nan"))
        return out


@dataclass(frozen=True, eq=False)
class Study:
    scenario: Scenario
    noise: tuple
    plant: Robot
    paths: dict
    metrics: dict
    lemma1: dict
    labels: dict
    learning: dict = dataclasses.field(default_factory=dict)  # key -> LearningError


def _metrics(paths: Paths, b: Build, scenario: Scenario, P_m: np.ndarray | None) -> Metrics:
    n_a = b.dynamics.n - 1
    t = paths.t
    q_b = paths.x[:, :, n_a]
    target = buffered(b.design.reference.target.function())
    q_bd = np.array([target(tk)[0][0] for tk in t])
    with np.errstate(over="ignore", invalid="ignore"):
        bad = ~np.isfinite(q_b) | (np.abs(q_b) >= scenario.fall_angle)
        fell_at = np.array([t[np.argmax(row)] if row.any() else np.nan for row in bad])
        lo, hi = scenario.window
        window = (t - t[0] >= lo) & (t - t[0] <= hi)
        rms = np.sqrt(np.mean((q_b - q_bd)[:, window] ** 2, axis=1))
        peak_angle = np.max(np.abs(q_b), axis=1)
        peak_force = np.max(np.abs(paths.tau), axis=(1, 2))
        inner = window[:-1] & window[1:]  # periods with both ends in the window
        force_rms = np.sqrt(np.mean(paths.tau[:, inner[:paths.tau.shape[1]]] ** 2, axis=(1, 2)))
        rate = np.diff(paths.tau, axis=1) / (t[1] - t[0])
        force_rate = np.sqrt(np.mean(rate[:, inner[1:paths.tau.shape[1]]] ** 2, axis=(1, 2)))
        q_all = paths.x[:, :, :b.dynamics.n]
        travel = np.stack([np.nanmin(q_all[:, :, :n_a], axis=1),
                           np.nanmax(q_all[:, :, :n_a], axis=1)], axis=2)
        left = None
        position = b.design.limits.position
        if position is not None:
            left = np.zeros(q_all.shape[0], dtype=bool)
            for i, bounds in enumerate(position):
                if bounds is not None:
                    left |= np.any((q_all[:, :, i] < bounds[0]) | (q_all[:, :, i] > bounds[1])
                                   | ~np.isfinite(q_all[:, :, i]), axis=1)
    settling = peak_e = plateau = None
    if paths.signals is not None and P_m is not None:
        e = paths.signal("e")
        with np.errstate(over="ignore", invalid="ignore"):
            norm = np.sqrt(np.einsum("pti,ij,ptj->pt", e, P_m, e))
        t_sig = t[:-1]
        inside = t_sig - t[0] <= hi
        settling = np.full(norm.shape[0], np.nan)
        peak_e = np.nanmax(np.where(np.isfinite(norm), norm, np.nan), axis=1)
        late = (t_sig - t[0] >= 0.5 * (lo + hi)) & inside
        plateau = np.median(norm[:, late], axis=1)
        for i, row in enumerate(norm[:, inside]):
            outside = ~(row <= scenario.band)
            if not outside.any():
                settling[i] = t_sig[0]
            elif not outside[-1]:
                settling[i] = t_sig[inside][np.nonzero(outside)[0][-1] + 1]
    return Metrics(rms, peak_angle, peak_force, fell_at, force_rms, force_rate, settling, peak_e,
                   plateau, float(t[0]), travel, left)


def lemma1_bound(controller, e: np.ndarray) -> float:
    """Lemma 1's bound on the expected settling time from the matching error ``e``.

    ``E[T] ≤ V^{1-γ} / (c (1-γ))`` with (42): ``γ = 3/4``, ``V = U_1 = (eᵀ P_m e)² / (2 m̄)``,
    ``c = k_0 (2 m̄ / ‖P_m‖²)^{3/4}``, ``k_0 = 2 k_1 ‖P_m‖² ‖B‖`` (``k_1 = k_r``, ``‖B‖ = 1``).

    Parameters
    ----------
    controller : Controller
    e : (2(n-1),) array

    Returns
    -------
    float
        The bound in seconds.
    """
    P_m, m_bar = controller.P_m, controller.m_bar
    norm_P = np.linalg.norm(P_m, 2)
    k0 = 2.0 * controller.config.k_r * norm_P ** 2
    c = k0 * (2.0 * m_bar / norm_P ** 2) ** 0.75
    V = float(e @ P_m @ e) ** 2 / (2.0 * m_bar)
    return V ** 0.25 / (c * 0.25)


def lemma1_study(controller, paths: Paths, metrics: Metrics) -> dict:
    """Lemma 1's bound from the largest matching error of the paths that stayed up, the
    measured time from there into the band, and the size of the cubic part of (37).

    Returns a dict with ``path``, ``t_peak``, ``peak`` (‖e‖_Pm), ``bound`` (s), ``measured`` (s;
    NaN if that path never settled) and ``cubic_peak``, ``linear_peak`` (N): the largest
    ``k_r eᵀP_m e + k_3 (‖P_m‖‖e‖)²`` and ``k_2 |Bᵀ P_m e|`` over the run.
    """
    standing = np.isnan(metrics.fell_at)
    if not standing.any():
        return {}
    cfg = controller.config
    e = paths.signal("e")[standing]
    P_m = controller.P_m
    rho = np.einsum("pti,ij,ptj->pt", e, P_m, e)
    norm = np.sqrt(rho)
    i, k = np.unravel_index(np.argmax(norm), norm.shape)
    cubic = cfg.k_r * rho + controller.k3 * (np.linalg.norm(P_m, 2)
                                              * np.linalg.norm(e, axis=2)) ** 2
    n_a = e.shape[2] // 2
    linear = cfg.k2 * np.abs(np.einsum("ij,ptj->pti", P_m[n_a:], e))
    settled = metrics.settling[standing][i]
    return {"path": int(np.nonzero(standing)[0][i]), "t_peak": float(paths.t[k]),
            "peak": float(norm[i, k]), "bound": lemma1_bound(controller, e[i, k]),
            "measured": float(max(0.0, settled - paths.t[k])) if np.isfinite(settled)
            else float("nan"),
            "cubic_peak": float(np.max(cubic)), "linear_peak": float(np.max(linear))}


MAX_HORIZON = 3600.0  # s of closed loop per simulated path (the C API itself runs unbounded)


def check_horizon(t_end: float) -> None:
    """Refuse a simulated horizon ``t_end`` (s from ``t0``) that is not positive or longer than
    :data:`MAX_HORIZON`. The controller runs past the LQR's horizon on its continuation
    (:mod:`pjnn_sym.continuation`), so the horizon is a cost, not a validity, limit."""
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and 0.0 < t_end <= MAX_HORIZON):
        raise ValidationError("--t-end", f"{t_end!r} s", f"a horizon t_end in (0, "
                              f"{MAX_HORIZON:g}] s (longer runs: the generated C, which runs "
                              "for as long as it is called)")


def run_study(b: Build, scenario: Scenario, progress: bool = True) -> Study:
    """Run every controller of ``scenario`` on the perturbed plant, on the same noise paths.

    Parameters
    ----------
    b : pipeline.Build
        A design with its controller.
    scenario : Scenario
    progress : bool
        Show a progress bar per controller (tqdm, on stderr).

    Returns
    -------
    Study
        The paths and metrics of every controller, Lemma 1's figures and the row labels.
    """
    if b.control is None:
        raise ValidationError("design.controller", "is missing",
                              "a design with controller= (the study simulates its controller)")
    config = b.design.controller
    d = b.dynamics
    n = d.n
    weights = b.design.reference.weights
    check_horizon(scenario.t_end)
    noise = config.noise if scenario.noise is None else check_noise(scenario.noise, n)
    plant_robot = perturbed_robot(b.design.robot, scenario.mismatch)
    true_dynamics = derive(plant_robot)
    stepper = plant_step(true_dynamics, config.dt, noise, "true_plant_step")
    ref = b.design.reference
    x0s, seeds = [], []
    rig = rig_start(b.plan, b.design.reference.dq0)  # at rest where the plan chose
    for start in scenario.starts:
        for s in range(scenario.seeds):
            x0 = rig.copy()
            x0[n - 1] = start
            x0s.append(x0)
            seeds.append(scenario.first_seed + s)
    x0s = np.array(x0s)
    t0 = ref.weights.t0
    results, metrics, learning = {}, {}, {}
    true_part = partition(true_dynamics)
    every = max(1, int(round(SNAPSHOT_PERIOD / config.dt)))
    for key in scenario.controllers:
        ctrl = study_controller(b, key, true_part, scenario.lqr_weights)
        adaptive = key in ADAPTIVE
        # every controller starts from the measurement (the same actuated state on every path)
        start_xc = ctrl.start_state(rig) if hasattr(ctrl, "start_state") else ctrl.xc0
        step, xc0, monitor = sensed(scenario.sensing or Sensing(), ctrl.step, start_xc,
                                    config.dt, ctrl.monitor)
        paths = simulate(step, xc0, stepper, x0s, seeds, config.dt, t0,
                         t0 + scenario.t_end, monitor=monitor,
                         signal_names=ctrl.signal_names, label=key, progress=progress,
                         snapshot_every=every if adaptive else None)
        results[key] = paths
        metrics[key] = _metrics(paths, b, scenario, None if key == "lqr" else ctrl.P_m)
        stood = np.isnan(metrics[key].fell_at)
        if adaptive and stood.any():  # what the paths that stayed up learned
            learning[key] = learning_error(ctrl, b.design.reference, b.lqr, true_part,
                                           paths.snapshot_t, paths.snapshots[stood])
    lemma = lemma1_study(b.controller, results.get("honn"), metrics.get("honn")) \
        if "honn" in results else {}
    labels = dict(CONTROLLERS, honn=f"HONN, {'fitted' if config.init == 'fit' else 'zero'} "
                  "initial weights (the design's)",
                  **{key: label for key, (label, _) in ABLATIONS.items()})
    return Study(scenario, tuple(noise), plant_robot, results, metrics, lemma, labels, learning)


def ablated_config(config, key: str):
    """The design's controller options with the part ``key`` of :data:`ABLATIONS` off."""
    changes = dict(ABLATIONS[key][1])
    if "gamma" in changes:
        changes["gamma"] = dict(config.gamma, **changes["gamma"])
    return dataclasses.replace(config, **changes)


def study_controller(b: Build, key: str, true_part, lqr_weights: dict | None = None):
    """The controller ``key`` of :data:`CONTROLLERS` or :data:`ABLATIONS` for the build ``b``
    and the true plant's partition (``lqr_weights``: those of :func:`lqr_peer_weights`)."""
    config = b.design.controller
    if key == "honn":
        return b.controller
    if key == "honn_zero":
        return design_controller(b.design, b.mechanics, b.reference,
                                 dataclasses.replace(config, init="zero"))
    if key in ABLATIONS:
        return design_controller(b.design, b.mechanics, b.reference, ablated_config(config, key))
    if key == "model":
        return model_based(b, true_part)
    if key == "nominal":
        return model_based(b, b.partition)
    return infinite_horizon_lqr(b, *lqr_peer_weights(b.dynamics.n, lqr_weights))
