"""Example robots shared by the tests and the benchmarks.

One definition of each, so that a test and a benchmark that name the same robot build the same
model. The designs of ``designs/`` are the shipped examples with a controller; the robots here
are bare models used to exercise the dynamics and the code generation at several sizes.
"""

from __future__ import annotations

from .robot import Link, Robot, rod_inertia

ROD_MASS_KG = 1.0
"""Mass of every rod of :func:`planar_chain` (kg)."""

ROD_LENGTH_M = 0.5
"""Length of every rod of :func:`planar_chain` (m); its centre of mass is at mid-length."""


def planar_chain(n: int) -> Robot:
    """A planar chain of ``n`` uniform rods hanging on parallel revolute joints.

    Rod ``i`` has mass :data:`ROD_MASS_KG` (kg) and length :data:`ROD_LENGTH_M` (m), its centre
    of mass at mid-length along the link's ``z`` and the thin-rod inertia ``m L² / 12`` (kg·m²)
    about the two axes normal to it. Every joint turns about ``y``; joint 0 sits at the origin,
    joint ``i > 0`` at the tip of rod ``i - 1``. Gravity is the default ``(0, 0, -9.81)`` m/s².
    Every joint is actuated except the last, which is passive.

    This is the robot of the benchmarks' derivation, evaluation and code-size tables
    (benchmarks/run.py), of the compile profile and of the articulated-body tests; the sympy and
    Pinocchio peers of the benchmarks build the same chain from the same constants.

    Parameters
    ----------
    n : int
        Number of links (and joints), ``n >= 2`` for a chain with an actuated and a passive
        joint.

    Returns
    -------
    Robot
        The chain, named ``f"chain{n}"``, joints ``j0`` … ``j{n-1}``.

    Examples
    --------
    >>> from pjnn_sym.examples import planar_chain
    >>> robot = planar_chain(3)
    >>> robot.name, robot.n
    ('chain3', 3)
    """
    return Robot(f"chain{n}", tuple(
        Link(f"j{i}", "revolute", axis=(0, 1, 0), mass=ROD_MASS_KG, com=(0, 0, ROD_LENGTH_M / 2),
             inertia=rod_inertia(ROD_MASS_KG, ROD_LENGTH_M, "z"),
             origin_xyz=(0, 0, ROD_LENGTH_M if i else 0.0), actuated=i < n - 1)
        for i in range(n)))
