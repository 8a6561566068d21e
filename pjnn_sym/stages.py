"""The frozen results of the pipeline's stages, and the :class:`Build` that holds them.

Each stage is a pure function of the previous stages' results (``pjnn_sym.pipeline``):

==================  ============================  ==========================================
stage               function                      result
==================  ============================  ==========================================
model               ``model_stage(design)``       :class:`Mechanics`
reference design    ``reference_stage(...)``      :class:`ReferenceDesign`
controller          ``control_stage(...)``        :class:`ControlDesign`
==================  ============================  ==========================================

Functions of one stage take the results they use, by type (``design_controller(design,
mechanics, reference, config)``); the whole :class:`Build` is taken only where everything is
used (code generation, reports, certification, the studies).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .errors import ModelError

if TYPE_CHECKING:
    import casadi as ca

    from .continuation import Continuation
    from .controller import Controller
    from .design import Design
    from .dynamics import Dynamics, PropertyReport
    from .estimator import Estimator
    from .gains import IdealGains
    from .lqr import FiniteHorizonLqr
    from .partition import Partition, PartitionReport
    from .plan import IdealGenerator, Plan
    from .plausible import Bounds


@dataclass(frozen=True, eq=False)
class Mechanics:
    """Stage result 'model': the robot's dynamics, its actuated/passive partition and the ideal
    gains, with their verification.

    ``functions`` holds the Functions generated as ``mass_matrix``, ``coriolis``, ``gravity``
    in the form ``method`` (:func:`pjnn_sym.aba.model_functions`); for the recursive form
    ``error`` is its worst relative difference from the closed forms.
    """

    dynamics: Dynamics
    properties: PropertyReport
    partition: Partition
    partition_report: PartitionReport
    gains: IdealGains
    matching: float
    functions: dict
    method: str
    error: float


@dataclass(frozen=True, eq=False)
class ReferenceDesign:
    """Stage result 'reference': the ideal generator (46), the nominal plan, the
    finite-horizon LQR solved for it, and the reference table the controller reads and the
    generated ``reference_gains`` exports.

    ``table`` is ``t -> [vec K_d, vec C_d, F_η, q_ad^p, q̇_ad^p, v^p]``
    (:func:`pjnn_sym.controller.reference_table`), ``table_columns`` its blocks
    ``(name, length)``.
    """

    generator: IdealGenerator
    plan: Plan
    lqr: FiniteHorizonLqr
    table: ca.Function
    table_columns: tuple
    plan_table: np.ndarray  # plan.csv: t, q_ad, dq_ad on the grid, rounded (ledger "plan.table")
    continuation: Continuation  # the reference past the switch time (pjnn_sym.continuation)


@dataclass(frozen=True, eq=False)
class ControlDesign:
    """Stage result 'controller': the online controller, the plant steppers it is simulated
    and certified with (nominal, and at parameters ``p``), the velocity estimator of a
    design that declares its encoders (None otherwise), and the plausibility bounds of the
    samples its C API accepts (:func:`pjnn_sym.plausible.plausibility_bounds`)."""

    controller: Controller
    plant_step: ca.Function
    plant_step_p: ca.Function  # (x, tau_a, dW, p): the plant at parameters p
    bounds: Bounds  # what the typed C API accepts as a sample
    estimator: Estimator | None = None


def _stage_field(stage: str, field: str) -> property:
    """``Build.<field>``, read through from the stage ``stage`` (``"reference"`` or
    ``"control"``); raises :class:`ModelError` naming both when the design has no such stage."""
    option = "reference" if stage == "reference" else "controller"

    def read(self: "Build"):
        result = getattr(self, stage)
        if result is None:
            raise ModelError(f"design {self.design.name!r} has no {option} stage, so no "
                             f"{field} (design.{option} is None)")
        return getattr(result, field)
    return property(read, doc=f"``{stage}.{field}``; raises ModelError without that stage.")


@dataclass(frozen=True, eq=False)
class Build:
    """The stage results of one design: always the model; the reference design when the design
    has one (``design.reference``); the control design when it has a controller.

    Whether a stage exists is asked of the stage (``b.reference is None``,
    ``b.control is None``). The fields of the stages read through for convenience
    (``b.dynamics``, ``b.plan``, ``b.controller``); reading a field of an absent stage raises
    :class:`~pjnn_sym.errors.ModelError` naming it, never returns ``None``.

    The stages' decisions (the reference table, ``Controller.a_max``, ``ControlDesign.bounds``)
    are fixed when the stage runs: a design changed after the build (``dataclasses.replace(b,
    design=...)``) needs ``build(design)`` again before code generation.
    """

    design: Design
    mechanics: Mechanics
    reference: ReferenceDesign | None = None
    control: ControlDesign | None = None
    numbers: dict = field(default_factory=dict)  # the ledger's arrays (pjnn_sym.ledger)
    numbers_changed: tuple = ()  # recorded arrays that were not kept, one message each
    numbers_margin: dict = field(default_factory=dict)  # largest miss per array, tolerance units

    def __post_init__(self):
        if self.control is not None and self.reference is None:
            raise ModelError(f"design {self.design.name!r}: a control stage needs the "
                             "reference stage it was designed on")

    dynamics = property(lambda self: self.mechanics.dynamics)
    properties = property(lambda self: self.mechanics.properties)
    partition = property(lambda self: self.mechanics.partition)
    partition_report = property(lambda self: self.mechanics.partition_report)
    gains = property(lambda self: self.mechanics.gains)
    matching = property(lambda self: self.mechanics.matching)
    model = property(lambda self: self.mechanics.functions)
    model_method = property(lambda self: self.mechanics.method)
    model_error = property(lambda self: self.mechanics.error)
    generator = _stage_field("reference", "generator")
    plan = _stage_field("reference", "plan")
    lqr = _stage_field("reference", "lqr")
    controller = _stage_field("control", "controller")
    plant_step = _stage_field("control", "plant_step")
    plant_step_p = _stage_field("control", "plant_step_p")
    estimator = _stage_field("control", "estimator")
    bounds = _stage_field("control", "bounds")
