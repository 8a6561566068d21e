"""Shared fixtures: the shipped designs, their builds, and helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pjnn_sym.cli import load_design
from pjnn_sym.pipeline import build

ROOT = Path(__file__).resolve().parent.parent
DESIGNS = ("cart_pendulum", "pendubot", "three_link_arm", "gantry_pendulum")


def design_path(name: str) -> Path:
    return ROOT / "designs" / f"{name}.py"


@pytest.fixture(scope="session")
def designs():
    return {name: load_design(design_path(name)) for name in DESIGNS}


@pytest.fixture(scope="session")
def builds(designs):
    return {name: build(design) for name, design in designs.items()}


def relative_error(actual, expected) -> float:
    """``‖actual - expected‖∞ / ‖expected‖∞`` (absolute where ``expected`` is zero)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    scale = float(np.max(np.abs(expected))) if expected.size else 0.0
    error = float(np.max(np.abs(actual - expected))) if expected.size else 0.0
    return error / scale if scale > 0.0 else error
