"""Shared fixtures: the shipped designs, their builds, and helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pjnn_sym.workflow import load_design
from pjnn_sym.fileio import write_tree_atomically
from pjnn_sym import ledger
from pjnn_sym.pipeline import build

ROOT = Path(__file__).resolve().parent.parent
DESIGNS = ("cart_pendulum", "cart_pendulum_paper", "pendubot", "three_link_arm", "gantry_pendulum",
           "rail_arm")


def design_path(name: str) -> Path:
    return ROOT / "designs" / f"{name}.py"


@pytest.fixture(scope="session")
def designs():
    return {name: load_design(design_path(name)) for name in DESIGNS}


@pytest.fixture(scope="session")
def builds(designs):
    """Each shipped design built with the record of its committed folder (``numbers.json``), as
    its design script builds it: the numbers every test sees are the committed ones."""
    return {name: build(design, ledger.load(ROOT / "generated" / name))
            for name, design in designs.items()}


def relative_error(actual, expected) -> float:
    """``‖actual - expected‖∞ / ‖expected‖∞`` (absolute where ``expected`` is zero)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    scale = float(np.max(np.abs(expected))) if expected.size else 0.0
    error = float(np.max(np.abs(actual - expected))) if expected.size else 0.0
    return error / scale if scale > 0.0 else error


def random_inputs(fn, rng, q, dq) -> list:
    """Seeded inputs of a generated Function: the given state for ``q``, ``dq``; an SPD ``Md``;
    ``t`` inside and beyond the LQR horizon; N(0, 10²) entries otherwise."""
    values = []
    for i in range(fn.n_in()):
        arg, shape = fn.name_in(i), fn.size_in(i)
        if arg == "Md":
            A = rng.normal(size=shape)
            values.append(A @ A.T + 0.5 * np.eye(shape[0]))
        elif arg == "t":
            values.append(rng.uniform(-1.0, 23.0))
        else:
            values.append({"q": q, "dq": dq}.get(arg, rng.normal(0.0, 10.0, shape)))
    return values


def with_certificate(name: str, out: Path) -> Path:
    """``out`` holding the committed manifest and record of numbers of design ``name``: a run
    into it keeps the committed numbers and so reuses the committed certificate (its key is
    checked by tests/test_certify.py, which also recomputes the cart-pendulum's) instead of
    certifying again."""
    committed = ROOT / "generated" / name
    write_tree_atomically(out, {file: (committed / file).read_bytes()
                                for file in ("manifest.json", ledger.LEDGER_FILE)
                                if (committed / file).is_file()})
    return out
