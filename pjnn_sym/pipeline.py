"""The design pipeline: design → dynamics → partition, each stage checked before the next.

``build(design)`` runs every stage and its independent check and raises before anything is
written if a check fails; ``codegen.generate`` then turns the result into the generated folder.
"""

from __future__ import annotations

from dataclasses import dataclass

from .design import Design
from .dynamics import Dynamics, PropertyReport, check_properties, derive, require_properties
from .errors import VerificationError
from .partition import Partition, PartitionReport, partition, verify_partition


@dataclass(frozen=True, eq=False)
class Build:
    """Every stage's result for one design, with the verification reports."""

    design: Design
    dynamics: Dynamics
    properties: PropertyReport
    partition: Partition
    partition_report: PartitionReport


def build(design: Design) -> Build:
    """Run the pipeline on ``design`` and verify every stage.

    Raises
    ------
    ModelError
        The robot cannot be handled (singular mass matrix, no passive-joint coupling).
    VerificationError
        A derived quantity fails its check (a bug; nothing is generated from it).
    """
    dynamics = derive(design.robot)
    properties = check_properties(dynamics)
    require_properties(properties, design.robot.name)
    part = partition(dynamics)
    report = verify_partition(part)
    if not report.passed:
        raise VerificationError(f"design {design.name!r}: partition identities fail: "
                                + "; ".join(report.failures()))
    return Build(design, dynamics, properties, part, report)
