"""Seeded random states of a robot, shared by every verification step and the tests."""

from __future__ import annotations

import numpy as np

from .robot import Robot

REVOLUTE_RANGE_RAD = np.pi
PRISMATIC_RANGE_M = 1.0
VELOCITY_RANGE = 2.0


def sample_states(robot: Robot, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` seeded random states ``(q, dq)``, each of shape ``(count, n)``.

    Revolute angles are uniform on ``[-π, π]`` rad, prismatic displacements on ``[-1, 1]`` m,
    velocities on ``[-2, 2]`` (rad/s or m/s).
    """
    rng = np.random.default_rng(seed)
    span = np.array([REVOLUTE_RANGE_RAD if link.is_revolute else PRISMATIC_RANGE_M
                     for link in robot.links])
    q = rng.uniform(-1.0, 1.0, (count, robot.n)) * span
    dq = rng.uniform(-VELOCITY_RANGE, VELOCITY_RANGE, (count, robot.n))
    return q, dq
