"""The design pipeline: design → dynamics → partition → gains → plan → LQR → controller, each
stage checked before the next.

``build(design)`` runs every stage and its independent check and raises before anything is
written if a check fails; ``codegen.generate`` then turns the result into the generated folder.
Each stage returns one frozen result: :class:`Mechanics` (:func:`model_stage`: dynamics,
partition, ideal gains, model functions), :class:`ReferenceDesign` (:func:`reference_stage`:
generator, plan, LQR and the reference table) and :class:`ControlDesign`
(:func:`control_stage`: controller, plant steppers, estimator, plausibility bounds); a
:class:`Build` holds them, the last two only when the design asks for them (the classes are
defined in :mod:`pjnn_sym.stages`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np
from scipy.interpolate import CubicSpline

from .aba import model_functions, model_mismatch
from .continuation import continue_reference
from .controller import design_controller, reference_table, usable_end
from .design import Design, Reference
from .dynamics import check_properties, derive, parametric_dynamics, require_properties
from .errors import ModelError, VerificationError
from .ledger import quantized, recording, rounded
from .estimator import design_estimator
from .gains import ideal_gains, matching_residual
from .lqr import FiniteHorizonLqr, solve_tracking, time_grid
from .partition import Partition, partition, verify_partition
from .plan import IdealGenerator, Plan, drift_free_velocity, ideal_generator, nominal_plan
from .plausible import plausibility_bounds
from .sde import parametric_plant_step, plant_step
from .stages import Build, ControlDesign, Mechanics, ReferenceDesign

__all__ = ["Build", "ControlDesign", "Mechanics", "ReferenceDesign", "build", "model_stage",
           "reference_stage", "control_stage"]

MATCHING_TOLERANCE = 1e-9
MODEL_TOLERANCE = 1e-10  # recursive M, C, g against the closed forms, relative
# relative precision of the drift-free initial velocity's search (plan.drift_free_velocity): two
# code paths of numpy/OpenBLAS gave velocities 2e-7 apart on the pendubot
SEARCH_PRECISION = 1e-6


def build(design: Design, reference: Mapping[str, np.ndarray] | None = None) -> Build:
    """Run the pipeline on ``design`` and verify every stage.

    Parameters
    ----------
    design : Design
        The design.
    reference : mapping of str to array, optional
        A record of numbers (the ``numbers.json`` of a generated folder, :func:`ledger.load`):
        every rounded array the build recomputes within ``ledger.TOLERANCE`` units of its last
        kept digit of the recorded one is taken as recorded (:mod:`pjnn_sym.ledger`), so that
        regenerating a folder on another machine keeps its bytes.

    Returns
    -------
    Build
        The stages' results; ``numbers`` holds every rounded array, ``numbers_changed`` says
        which recorded arrays were not kept and why.

    Raises
    ------
    ModelError
        The robot cannot be handled (singular mass matrix, no passive-joint coupling).
    VerificationError
        A derived quantity fails its check (a bug; nothing is generated from it).
    """
    with recording(reference) as ledger:
        mechanics = model_stage(design)
        stages = None if design.reference is None else reference_stage(mechanics, design)
        control = None if stages is None or design.controller is None else \
            control_stage(design, mechanics, stages)
    return Build(design, mechanics, stages, control, dict(ledger.entries),
                 tuple(ledger.changed), dict(ledger.margins))


def model_stage(design: Design) -> Mechanics:
    """Derive and verify the dynamics, the partition, the ideal gains and the model functions."""
    dynamics = derive(design.robot)
    properties = check_properties(dynamics)
    require_properties(properties, design.robot.name)
    part = partition(dynamics)
    report = verify_partition(part)
    if not report.passed:
        raise VerificationError(f"design {design.name!r}: partition identities fail: "
                                + "; ".join(report.failures()))
    gains = ideal_gains(part)
    matching = matching_residual(gains)
    if not matching <= MATCHING_TOLERANCE:
        raise VerificationError(f"design {design.name!r}: the ideal gains (26)-(27) do not "
                                f"reproduce the reference model (13) (residual {matching:.3g})")
    model, model_method = model_functions(dynamics, design.name, design.codegen.model)
    model_error = model_mismatch(dynamics, model) if model_method == "recursive" else 0.0
    if not model_error <= MODEL_TOLERANCE:
        raise VerificationError(f"design {design.name!r}: the recursive M, C, g differ from the "
                                f"closed forms by {model_error:.3g} (relative)")
    return Mechanics(dynamics, properties, part, report, gains, matching, model, model_method,
                     model_error)


def reference_stage(mechanics: Mechanics, design: Design) -> ReferenceDesign:
    """The plan and the LQR of ``design.reference``, checked against the travel and speed
    limits, and the reference table built from them (once: the controller and the generated
    ``reference_gains`` read the same Function)."""
    generator, plan, solution = reference_design(mechanics.partition, design.reference)
    check_plan_limits(plan, design.limits.position, design.robot.joint_names)
    check_plan_speeds(plan, design.limits.velocity, design.robot.joint_names)
    dt = design.controller.dt if design.controller is not None else design.reference.step
    spec = design.reference
    continuation = continue_reference(solution, plan, spec.target, spec.period,
                                      spec.period_source, usable_end(solution), dt)
    table, columns = reference_table(design.name, solution, plan, continuation)
    plan_table = quantized(np.column_stack([plan.t, plan.q_ad, plan.dq_ad]), axis=0,
                           name="plan.table")
    return ReferenceDesign(generator, plan, solution, table, columns, plan_table, continuation)


def control_stage(design: Design, mechanics: Mechanics,
                  reference: ReferenceDesign) -> ControlDesign:
    """The controller ``design.controller`` on the reference design, its plant steppers and
    (with sensing) its velocity estimator."""
    config = design.controller
    controller = design_controller(design, mechanics, reference, config)
    control = ControlDesign(
        controller,
        plant_step(mechanics.dynamics, config.dt, config.noise, f"{design.name}_plant_step"),
        parametric_plant_step(parametric_dynamics(design.robot), config.dt, config.noise,
                              f"{design.name}_plant_step_p"),
        plausibility_bounds(design, mechanics.dynamics, reference.plan))
    if design.sensing is None:
        return control
    return replace(control, estimator=design_estimator(design, mechanics.dynamics, controller,
                                                       design.sensing))


def check_plan_limits(plan: Plan, position: tuple | None, names: tuple) -> None:
    """Raise if the nominal plan leaves a joint's travel ``limits.position``, naming the joint,
    the first time it leaves, and the travel the plan needs."""
    if position is None:
        return
    columns = np.column_stack([plan.q_ad, plan.q_b])
    for i, bounds in enumerate(position):
        if bounds is None:
            continue
        lo, hi = bounds
        outside = np.nonzero((columns[:, i] < lo) | (columns[:, i] > hi))[0]
        if outside.size:
            k = outside[0]
            raise ModelError(
                f"plan: joint {names[i]!r} leaves its limits.position [{lo:g}, {hi:g}] at t = "
                f"{plan.t[k]:.3f} s (q = {columns[k, i]:.4g}); the plan needs "
                f"[{columns[:, i].min():.4g}, {columns[:, i].max():.4g}] over "
                f"[{plan.t[0]:g}, {plan.t[-1]:g}] s. Let the plan choose the actuated joints' "
                "initial velocity (plan.dq0 entries None), give a posture, or a target that "
                "needs less travel")


def check_plan_speeds(plan: Plan, velocity: tuple | None, names: tuple) -> None:
    """Raise if the nominal plan is faster than a joint's ``limits.velocity``, naming the joint,
    the first time and the speed the plan needs (the C API would refuse the plan's own
    samples as implausible beyond 1.5 times the limit, and the rig cannot follow it)."""
    if velocity is None:
        return
    speeds = np.abs(np.column_stack([plan.dq_ad, plan.dq_b]))
    for i, limit in enumerate(velocity):
        if limit is None:
            continue
        outside = np.nonzero(speeds[:, i] > limit)[0]
        if outside.size:
            k = outside[0]
            raise ModelError(
                f"plan: joint {names[i]!r} exceeds its limits.velocity {limit:g} at t = "
                f"{plan.t[k]:.3f} s (|dq| = {speeds[k, i]:.4g}); the plan needs up to "
                f"{speeds[:, i].max():.4g}. Raise the limit if the joint can go faster, or "
                "slow the target")


def reference_design(part: Partition, reference: Reference
                     ) -> tuple[IdealGenerator, Plan, FiniteHorizonLqr]:
    """The nominal plan under ``v*`` and the finite-horizon LQR solved for it."""
    weights = reference.weights
    t = time_grid(weights, reference.step)
    generator = ideal_generator(part, reference.target)
    q0 = np.array(reference.q0)
    # the chosen velocity is a search's, known to its precision: kept as recorded within it
    searched = np.array([SEARCH_PRECISION if v is None else 0.0 for v in reference.dq0])
    dq0 = rounded(drift_free_velocity(generator, q0, reference.dq0, t), name="plan.dq0",
                  rtol=searched)  # the given entries by the digit rule
    plan = nominal_plan(generator, q0, dq0, t)
    # the plan is C² (q̈_ad = v* is continuous): a cubic spline of its nodes feeds the costate
    spline = CubicSpline(t, plan.qbar_d(), axis=0)
    solution = solve_tracking(weights, spline, reference.step)
    return generator, plan, solution
