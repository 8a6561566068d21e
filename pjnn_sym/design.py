"""A design: everything a design script specifies for one robot (frozen and validated).

A design names its robot and, optionally, the offline reference design: the passive-joint
target with the gains of (45), the initial state of the plan, and the LQR weights and horizon of
(19); and, with a reference design, the online controller (control period, noise gains, HONN
configuration, adaptation and robust gains: :class:`~pjnn_sym.controller.ControllerConfig`).
``make_design`` is the factory design scripts call; unknown options are rejected.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import validate
from .aba import MODEL_CODE
from .continuation import target_period
from .errors import ValidationError
from .controller import ControllerConfig, make_controller_config
from .lqr import LqrWeights, make_weights, time_grid
from .plan import PassiveTarget, check_target_values, make_posture, make_target
from .requirements import (RMS_BOUND_PATHS, Envelope, Requirements, make_envelope,
                           make_requirements, paths_for)
from .robot import Robot
from .sensing import Sensing, check_cutoff

LQR_OPTIONS = ("Q", "M_d", "t0", "tf", "step", "Qf")
PLAN_OPTIONS = ("q_bd", "k1", "k2", "q0", "dq0", "posture", "period")
CODEGEN_OPTIONS = ("model",)
LIMIT_OPTIONS = ("effort", "position", "velocity")


@dataclass(frozen=True)
class Limits:
    """The robot's physical limits.

    ``effort`` is the actuator limit of each actuated joint (N for a prismatic joint, N·m for a
    revolute one), or ``None`` for an unlimited actuator. The generated controller never commands
    more, and its weight laws stop integrating while an actuator saturates (anti-windup).
    ``position`` holds, per joint in joint order, its travel ``(lo, hi)`` (m or rad) or ``None``
    (unlimited); the nominal plan must stay within it (the design is rejected otherwise) and the
    tracking study counts the paths that leave it. ``velocity`` holds, per joint, the largest
    speed it can physically reach (m/s or rad/s, e.g. a URDF ``<limit velocity>``) or ``None``;
    with the travel it sets the plausibility bounds of the C API (:mod:`pjnn_sym.plausible`).
    """

    effort: tuple | None = None
    position: tuple | None = None
    velocity: tuple | None = None

    def as_dict(self) -> dict:
        return {"effort": None if self.effort is None else list(self.effort),
                "position": None if self.position is None else
                [None if p is None else list(p) for p in self.position],
                "velocity": None if self.velocity is None else list(self.velocity)}


DESIGN_SENSING_OPTIONS = ("resolution", "cutoff")
MIN_RESOLUTION, MAX_RESOLUTION = 1e-12, 0.1  # m or rad per count: beyond, no encoder


def make_design_sensing(robot: Robot, sensing: Mapping | None,
                        controller: ControllerConfig | None = None) -> Sensing | None:
    """Validate ``make_design(..., sensing=...)``: the encoders of the rig (``resolution``, one
    count per joint in m or rad, > 0) and optionally the velocity filter's ``cutoff`` (Hz; by
    default the design step chooses it, :mod:`pjnn_sym.estimator`)."""
    if sensing is None:
        return None
    options = validate.check_options("sensing", sensing, DESIGN_SENSING_OPTIONS)
    if "resolution" not in options:
        raise ValidationError("sensing.resolution", "is missing",
                              f"{robot.n} encoder resolutions > 0 (m or rad per count), one per "
                              "joint")
    values = validate.check_array("sensing.resolution", options["resolution"], (robot.n,))
    if not np.all((values >= MIN_RESOLUTION) & (values <= MAX_RESOLUTION)):
        raise ValidationError("sensing.resolution", f"{values.tolist()}",
                              f"{robot.n} values in [{MIN_RESOLUTION:g}, {MAX_RESOLUTION:g}] "
                              "(m or rad per count), one per joint")
    cutoff = options.get("cutoff")
    if cutoff is not None:
        cutoff = validate.check_positive("sensing.cutoff", cutoff, "Hz")
        if controller is not None:
            check_cutoff(cutoff, controller.dt)
    return Sensing(tuple(float(v) for v in values), "filter", cutoff, 0)


def make_limits(robot: Robot, limits: Mapping | None) -> Limits:
    """Validate ``make_design(..., limits=...)`` for ``robot``."""
    options = validate.check_options("limits", {} if limits is None else limits, LIMIT_OPTIONS)
    position = _position_limits(robot, options.get("position"))
    velocity = _velocity_limits(robot, options.get("velocity"))
    effort = options.get("effort")
    if effort is None:
        return Limits(position=position, velocity=velocity)
    actuated = robot.links[:-1]
    units = ", ".join(f"{link.name}: {'N·m' if link.is_revolute else 'N'}" for link in actuated)
    values = validate.check_array("limits.effort", effort, (len(actuated),))
    if not np.all(values > 0):
        raise ValidationError("limits.effort", f"{values.tolist()}",
                              f"{len(actuated)} finite values > 0, one per actuated joint ({units})")
    return Limits(tuple(float(v) for v in values), position, velocity)


def _velocity_limits(robot: Robot, value: object) -> tuple | None:
    """``limits.velocity``: one speed > 0 (m/s or rad/s) or ``None`` per joint."""
    if value is None:
        return None
    names = robot.joint_names
    valid = (f"{robot.n} entries in joint order ({', '.join(names)}), each a speed > 0 (m/s or "
             "rad/s) or None")
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != robot.n:
        raise ValidationError("limits.velocity", f"{value!r}", valid)
    out = tuple(None if v is None else validate.check_positive(
        f"limits.velocity[{i}] ({names[i]})", v, "m/s or rad/s") for i, v in enumerate(value))
    return None if all(v is None for v in out) else out


def _position_limits(robot: Robot, value: object) -> tuple | None:
    """``limits.position``: one ``(lo, hi)`` with ``lo < hi`` (m or rad) or ``None`` per joint."""
    if value is None:
        return None
    names = robot.joint_names
    valid = f"{robot.n} entries in joint order ({', '.join(names)}), each (lo, hi) or None"
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != robot.n:
        raise ValidationError("limits.position", f"{value!r}", valid)
    out = []
    for i, entry in enumerate(value):
        field_name = f"limits.position[{i}] ({names[i]})"
        if entry is None:
            out.append(None)
            continue
        pair = validate.check_array(field_name, entry, (2,))
        if not pair[0] < pair[1]:
            raise ValidationError(field_name, f"{pair.tolist()}", "(lo, hi) with lo < hi")
        out.append((float(pair[0]), float(pair[1])))
    return None if all(p is None for p in out) else tuple(out)


@dataclass(frozen=True)
class CodegenConfig:
    """How the C is generated where there is a choice.

    ``model`` is the form of ``mass_matrix``, ``coriolis`` and ``gravity``
    (:func:`pjnn_sym.aba.model_functions`): ``"closed_form"`` (fewest operations when run),
    ``"recursive"`` (one inverse-dynamics kernel: ``O(n)`` code, less C and compile time for
    long chains) or ``"auto"`` (the recursion when it at least halves the code).
    """

    model: str = "auto"

    def __post_init__(self) -> None:
        validate.check_choice("codegen.model", self.model, MODEL_CODE)


@dataclass(frozen=True, eq=False)
class Reference:
    """The offline reference design: passive target (45), plan start, LQR weights (19).

    ``step`` (s) is the grid of the plan and of the tabulated ``K_d, C_d, F_η``.
    """

    target: PassiveTarget
    q0: tuple
    dq0: tuple
    weights: LqrWeights
    step: float
    period: float | None = None  # of the target, for the continuation (pjnn_sym.continuation)
    period_source: str = "rest"  # "declared" (plan.period), "detected" (its text) or "rest"


@dataclass(frozen=True)
class Design:
    """A validated design.

    Parameters
    ----------
    name : str
        Identifier; the generated folder is ``generated/<name>/`` and every C symbol is
        prefixed ``<name>_``.
    robot : Robot
        The manipulator, passive joint last.
    description : str
        One line shown in reports and the manifest.
    reference : Reference or None
        The offline reference design (built by ``make_design`` from its ``lqr`` and ``plan``).
    controller : ControllerConfig or None
        The online controller (needs the reference design).
    source : str
        Where the robot description came from (markdown, shown in ``report.md``), e.g.
        :meth:`pjnn_sym.urdf.UrdfChain.summary`.
    codegen : CodegenConfig
        Code-generation choices (the form of the model functions).
    limits : Limits
        The actuator limits (the controller saturates at them).
    sensing : Sensing or None
        The rig's encoders (and velocity filter cut-off, or None to choose it): a design with
        sensing gets the positions-only step ``<name>_ctrl_step_q`` (:mod:`pjnn_sym.estimator`).
    requirements : Requirements
        What the closed loop must meet (:mod:`pjnn_sym.requirements`).
    envelope : Envelope or None
        Where it is certified (a design with a controller always has one).
    """

    name: str
    robot: Robot
    description: str = ""
    reference: Reference | None = None
    controller: ControllerConfig | None = None
    source: str = ""
    codegen: CodegenConfig = CodegenConfig()
    limits: Limits = Limits()
    sensing: Sensing | None = None
    requirements: Requirements = Requirements()
    envelope: Envelope | None = None

    def __post_init__(self) -> None:
        validate.check_identifier("design.name", self.name)
        if not isinstance(self.robot, Robot):
            raise ValidationError("design.robot", f"{self.robot!r} is not a Robot",
                                  "a pjnn_sym.Robot")
        if not isinstance(self.description, str) or "\n" in self.description:
            raise ValidationError("design.description", f"{self.description!r}",
                                  "a one-line string")
        if not isinstance(self.source, str):
            raise ValidationError("design.source", f"{self.source!r}", "a string (markdown)")
        if not isinstance(self.codegen, CodegenConfig):
            raise ValidationError("design.codegen", f"{self.codegen!r}",
                                  "a CodegenConfig (pass codegen= to make_design)")
        if not isinstance(self.limits, Limits):
            raise ValidationError("design.limits", f"{self.limits!r}",
                                  "a Limits (pass limits= to make_design)")
        if self.limits.effort is not None and len(self.limits.effort) != self.robot.n - 1:
            raise ValidationError("design.limits.effort", f"{list(self.limits.effort)}",
                                  f"{self.robot.n - 1} values, one per actuated joint")
        if self.reference is not None and not isinstance(self.reference, Reference):
            raise ValidationError("design.reference", f"{self.reference!r}",
                                  "None or a Reference (pass lqr= and plan= to make_design)")
        if self.controller is not None:
            if not isinstance(self.controller, ControllerConfig):
                raise ValidationError("design.controller", f"{self.controller!r}",
                                      "None or a ControllerConfig (pass controller= to make_design)")
            if self.reference is None:
                raise ValidationError("design.controller", "needs the reference design",
                                      "lqr= and plan= with controller=")
        if self.sensing is not None:
            if not isinstance(self.sensing, Sensing) or len(self.sensing.resolution) \
                    != self.robot.n:
                raise ValidationError("design.sensing", f"{self.sensing!r}",
                                      "None or a Sensing with one resolution per joint (pass "
                                      "sensing= to make_design)")
            if self.controller is None:
                raise ValidationError("sensing", "needs the controller",
                                      "controller= too (the estimator feeds it)")
        if not isinstance(self.requirements, Requirements):
            raise ValidationError("design.requirements", f"{self.requirements!r}",
                                  "a Requirements (pass requirements= to make_design)")
        if self.envelope is not None and not isinstance(self.envelope, Envelope):
            raise ValidationError("design.envelope", f"{self.envelope!r}",
                                  "None or an Envelope (pass envelope= to make_design)")


def _reference(robot: Robot, lqr: Mapping, plan: Mapping) -> Reference:
    n, n_a = robot.n, robot.n - 1
    lqr = validate.check_options("lqr", lqr, LQR_OPTIONS)
    plan = validate.check_options("plan", plan, PLAN_OPTIONS)
    for key in ("Q", "M_d", "t0", "tf", "step"):
        if key not in lqr:
            raise ValidationError(f"lqr.{key}", "is missing", f"lqr options {', '.join(LQR_OPTIONS[:5])}")
    for key in ("q_bd", "k1", "k2"):
        if key not in plan:
            raise ValidationError(f"plan.{key}", "is missing", "plan options q_bd, k1, k2")
    weights = make_weights(lqr["Q"], lqr["M_d"], lqr["t0"], lqr["tf"], lqr.get("Qf"), n_a=n_a)
    grid = time_grid(weights, lqr["step"])  # validates the step before anything is solved
    step = float(lqr["step"])
    target = make_target(plan["q_bd"], plan["k1"], plan["k2"],
                         make_posture(plan.get("posture"), n_a))
    check_target_values(target, grid)
    q0 = validate.check_array("plan.q0", plan.get("q0", np.zeros(n)), (n,))
    period, source = target_period(target, plan.get("period", "auto"), weights.t0, weights.tf)
    return Reference(target, tuple(q0.tolist()), _initial_velocity(plan.get("dq0"), n), weights,
                     step, period, source)


def _initial_velocity(value: object, n: int) -> tuple:
    """``plan.dq0``: ``n`` numbers, where an actuated joint's entry may be ``None`` (the plan then
    chooses it, so that the joint does not drift: :func:`pjnn_sym.plan.drift_free_velocity`)."""
    if value is None:
        return (0.0,) * n
    valid = (f"{n} initial velocities, one per joint; None for an actuated joint lets the plan "
             "choose it (no drift)")
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
        raise ValidationError("plan.dq0", f"{value!r}", valid)
    if value[n - 1] is None:
        raise ValidationError(f"plan.dq0[{n - 1}]", "is None for the passive joint",
                              "a number: the plan chooses only actuated joints' velocities")
    return tuple(None if v is None else validate.check_real(f"plan.dq0[{i}]", v)
                 for i, v in enumerate(value))


def make_design(name: str, robot: Robot, *, description: str = "",
                lqr: Mapping | None = None, plan: Mapping | None = None,
                controller: Mapping | None = None, source: str = "",
                codegen: Mapping | None = None, limits: Mapping | None = None,
                sensing: Mapping | None = None, requirements: Mapping | None = None,
                envelope: Mapping | None = None) -> Design:
    """Build a validated :class:`Design` (the factory design scripts call).

    Parameters
    ----------
    lqr : mapping, optional
        ``Q``, ``M_d`` ((n-1)×(n-1) SPD), ``t0``, ``tf`` (s, ``tf > t0``), ``step`` (s, the table
        grid) and optionally ``Qf`` (2(n-1)×2(n-1) PSD, default zero).
    plan : mapping, optional
        ``q_bd`` (text, an expression of ``t``), ``k1``, ``k2`` (> 0) of (45), and the plan's
        initial state ``q0``, ``dq0`` (default zero; an actuated joint's ``dq0`` entry ``None``
        lets the plan choose it so that the joint does not drift); with several actuated joints optionally
        ``posture = {"home": [...], "kp": .., "kd": ..}``, a PD to a home position of the joints
        whose ``home`` is a number, in the null space of ``M_ba`` (:class:`~pjnn_sym.plan.Posture`).
    controller : mapping, optional
        The online controller's options (:class:`~pjnn_sym.controller.ControllerConfig`;
        ``dt`` is required); needs ``lqr`` and ``plan``.
    source : str, optional
        Where the robot came from (markdown for ``report.md``).
    codegen : mapping, optional
        ``model``: ``"auto"`` (default), ``"closed_form"`` or ``"recursive"``
        (:class:`CodegenConfig`).
    limits : mapping, optional
        ``effort``: one actuator limit > 0 per actuated joint (N or N·m), the most the
        controller ever commands; ``position``: per joint ``(lo, hi)`` or ``None``, the travel
        the plan must stay within (:class:`Limits`).
    sensing : mapping, optional
        ``resolution``: one encoder count per joint (m or rad, > 0); optionally ``cutoff`` (Hz),
        the velocity filter's cut-off (default: chosen by the design step). Adds the
        positions-only step ``<name>_ctrl_step_q`` to the C API; needs ``controller``.
    requirements, envelope : mapping, optional
        What the closed loop must meet and where it is certified before deployable C is
        written (:mod:`pjnn_sym.requirements`; every option has a default); need ``controller``.
    """
    if (lqr is None) != (plan is None):
        missing = "plan" if plan is None else "lqr"
        raise ValidationError(missing, "is missing", "both lqr and plan (the LQR is solved for "
                              "the plan), or neither")
    validate.check_identifier("design.name", name)
    if not isinstance(robot, Robot):
        raise ValidationError("design.robot", f"{robot!r} is not a Robot", "a pjnn_sym.Robot")
    reference = None if lqr is None else _reference(robot, lqr, plan)
    if controller is not None and reference is None:
        raise ValidationError("controller", "needs the reference design", "lqr= and plan= too")
    config = None if controller is None else make_controller_config(robot.n, controller)
    options = validate.check_options("codegen", {} if codegen is None else codegen,
                                     CODEGEN_OPTIONS)
    encoders = make_design_sensing(robot, sensing, config)
    if encoders is not None and config is None:
        raise ValidationError("sensing", "needs the controller",
                              "controller= too (the estimator feeds it)")
    if config is None and (requirements is not None or envelope is not None):
        raise ValidationError("requirements" if requirements is not None else "envelope",
                              "needs the controller", "controller= too (they are what its "
                              "closed loop must meet)")
    limit_set = make_limits(robot, limits)
    needs = make_requirements(robot, requirements)
    if needs.effort is not None and limit_set.effort is not None and any(
            r > e for r, e in zip(needs.effort, limit_set.effort)):
        raise ValidationError("requirements.effort", f"{list(needs.effort)} exceeds "
                              f"limits.effort {list(limit_set.effort)}",
                              "peak efforts at most the actuator limits (the controller "
                              "clips there; a larger requirement says nothing)")
    region = None if config is None else make_envelope(robot, envelope)
    if region is not None and not abs(region.start) < needs.fall_angle:
        raise ValidationError("envelope.start", f"{region.start!r} is a fall already "
                              f"(requirements.fall_angle = {needs.fall_angle:g})",
                              "a passive-joint start with |start| < fall_angle")
    if region is not None and region.paths is not None and region.paths < paths_for(needs.fall):
        raise ValidationError("envelope.paths", f"{region.paths} paths per point cannot bound "
                              f"the failure probability below requirements.fall = {needs.fall:g} "
                              "at 95 % even if none fails",
                              f"at least {paths_for(needs.fall)} (or a larger requirements.fall)")
    if region is not None and needs.rms is not None and region.paths is not None \
            and region.paths < RMS_BOUND_PATHS:
        raise ValidationError("envelope.paths", f"{region.paths} paths per point cannot bound "
                              "the 95th percentile of the RMS (requirements.rms) at 95 %",
                              f"at least {RMS_BOUND_PATHS} paths per point, or no rms "
                              "requirement")
    return Design(name=name, robot=robot, description=description, reference=reference,
                  controller=config, source=source, codegen=CodegenConfig(**options),
                  limits=limit_set, sensing=encoders, requirements=needs, envelope=region)
