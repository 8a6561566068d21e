"""The numbers ledger: how a generated folder comes out with the same bytes on every machine.

Every number that comes out of LAPACK, an ODE solver or an optimiser and reaches a generated
file (the LQR and plan tables, the Lyapunov solutions, the fitted weights, the plausibility
bounds, the plan's initial velocity) is rounded here, by :func:`rounded` (``DIGITS`` significant
digits) or :func:`quantized` (an absolute grid of ``DIGITS`` digits of the array's, or the
column's, largest magnitude), under a name such as ``"reference.table"``.

Rounding alone cannot give the same bytes everywhere: OpenBLAS picks its kernels per CPU, numpy
dispatches its loops per CPU and an adaptive ODE solver amplifies those last bits to its
tolerance (measured: forcing OpenBLAS's generic kernels moves the LQR costate by up to 1.5e-9,
0.15 of a unit of the 10th digit), so a value near a rounding boundary flips. The ledger is the
contract that can be kept:

* a build records every named array it rounded (:class:`Ledger`), and the generated folder
  holds that record as ``numbers.json``;
* a build given the folder's record (``build(design, reference=...)``) keeps a recorded array,
  bit for bit, when every recomputed value lies within ``TOLERANCE`` units of the last kept
  digit of the recorded one (the unit is ``10^(e - DIGITS + 1)`` for a value, or the grid, of
  magnitude ``10^e``); the first value that does not is named, with the difference.

The kept numbers then flow through the rest of the build, so the C, the certificate's key and
everything computed from them are those of the recorded folder. A fresh folder gets the
numbers of the machine that builds it; two machines' fresh folders agree to the tolerance, not
to the byte.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ValidationError

DIGITS = 10  # significant digits kept in numbers that come out of LAPACK or an ODE solver
TOLERANCE = 1.0  # units of the last kept digit by which a recomputed value may miss the record
LEDGER_FILE = "numbers.json"
FORMAT = "pjnn_sym numbers 1"


def _unit(magnitude: np.ndarray) -> np.ndarray:
    """The unit of the ``DIGITS``-th significant digit of ``magnitude`` (0 where it is 0)."""
    magnitude = np.asarray(magnitude, dtype=float)
    positive = magnitude > 0
    with np.errstate(divide="ignore"):
        exponent = np.floor(np.log10(np.where(positive, magnitude, 1.0)))
    return np.where(positive, 10.0 ** (exponent - DIGITS + 1), 0.0)


def rounded(values, name: str | None = None, rtol=0.0) -> np.ndarray:
    """Round to ``DIGITS`` significant digits; under ``name``, settled against the active
    ledger's record (:func:`recording`), within ``TOLERANCE`` units of the last kept digit or,
    for entries known only to a search's precision, ``rtol`` (per entry, broadcast; 0 for the
    digit rule) of the largest magnitude of those entries.

    Tables, fitted weights and Lyapunov solutions come out of LAPACK and ODE solvers, whose last
    bits differ between BLAS builds and CPUs; the rounding is far below the tables'
    interpolation error (~h² |f''| / 8) and the fits' error.
    """
    raw = np.asarray(values, dtype=float)
    result = np.vectorize(lambda x: float(f"{x:.{DIGITS}g}"), otypes=[float])(raw)
    unit = _unit(np.maximum(np.abs(raw), np.abs(result)))
    return _settle(name, raw, result, unit, rtol)


def quantized(values, axis: int | None = None, name: str | None = None) -> np.ndarray:
    """Round to an absolute grid of ``DIGITS`` significant digits of the largest magnitude (of the
    whole array, or of each column with ``axis=0``); under ``name``, settled against the active
    ledger's record (:func:`recording`).

    For arrays whose entries span many scales (fitted weights, tables that cross zero), rounding
    each value to significant digits keeps noise digits in the tiny entries; a grid set by the
    largest entry removes them: ``q = 10^(⌊log10 max|v|⌋ - DIGITS + 1)``, ``v ↦ round(v / q) q``.
    """
    raw = np.asarray(values, dtype=float)
    peak = np.max(np.abs(raw), axis=axis, keepdims=axis is not None) if raw.size else 0.0
    grid = _unit(peak)
    with np.errstate(invalid="ignore", divide="ignore"):
        result = np.where(grid > 0, np.round(raw / np.where(grid > 0, grid, 1.0)) * grid, 0.0)
    unit = grid
    ledger = _ACTIVE.get()
    recorded = None if ledger is None or name is None else ledger.reference.get(name)
    if recorded is not None and recorded.shape == raw.shape and raw.size:
        # a peak that crosses a power of ten changes the grid tenfold: the coarser one decides
        unit = np.maximum(grid, _unit(np.max(np.abs(recorded), axis=axis,
                                             keepdims=axis is not None)))
    return _settle(name, raw, result, np.broadcast_to(unit, raw.shape), 0.0)


@dataclass
class Ledger:
    """The named arrays of one build: ``reference``, the record it may keep (a folder's
    ``numbers.json``); ``entries``, what the build used (kept or recomputed); ``changed``, one
    message per recorded array that was not kept; ``margins``, for every recorded array of the
    same shape, the largest difference of a recomputed value from it in units of its last
    kept digit, or of its search's precision (kept when at most ``TOLERANCE``)."""

    reference: Mapping[str, np.ndarray] = field(default_factory=dict)
    entries: dict = field(default_factory=dict)
    changed: list = field(default_factory=list)
    margins: dict = field(default_factory=dict)
    _units: dict = field(default_factory=dict, repr=False)  # each entry's unit, for repeats

    def settle(self, name: str, raw: np.ndarray, result: np.ndarray, unit: np.ndarray,
               rtol=0.0) -> np.ndarray:
        """``reference[name]`` if every ``raw`` value is within ``TOLERANCE · unit`` of it (or,
        where ``rtol > 0``, ``rtol`` of the largest recorded magnitude among those entries),
        else ``result`` (and a message in ``changed``); recorded in ``entries``. Margins are in
        units of the allowed difference divided by ``TOLERANCE``."""
        if not np.all(np.isfinite(raw)):
            raise ValueError(f"ledger entry {name!r}: non-finite values "
                             f"{raw[~np.isfinite(raw)][:3].tolist()}")
        rtol = np.broadcast_to(np.asarray(rtol, dtype=float), raw.shape)
        searched = rtol > 0.0
        if name in self.entries:  # the same array again (a stage asked twice): the same numbers
            previous, previous_unit = self.entries[name], self._units[name]
            if previous.shape != raw.shape or not np.all(np.abs(raw - previous)
                                                          <= TOLERANCE * previous_unit):
                raise ValueError(f"ledger entry {name!r}: two different arrays in one build")
            return previous.copy()
        value = np.array(result, dtype=float)
        recorded = self.reference.get(name)
        scale = float(np.max(np.abs(recorded[searched]))) if recorded is not None and \
            recorded.shape == raw.shape and searched.any() else float(
                np.max(np.abs(raw[searched]), initial=0.0))
        unit = np.where(searched, rtol * scale / TOLERANCE, unit)
        self._units[name] = unit
        if recorded is not None:
            if recorded.shape != value.shape:
                self.changed.append(f"{name}: shape {list(value.shape)}, recorded "
                                    f"{list(recorded.shape)}")
            else:
                gap = np.abs(raw - recorded)
                allowed = TOLERANCE * unit
                within = (gap <= allowed) | (raw == recorded)
                with np.errstate(invalid="ignore", divide="ignore"):
                    units = np.where(unit > 0, gap / np.where(unit > 0, unit, 1.0),
                                     np.where(gap > 0, np.inf, 0.0))
                self.margins[name] = float(np.max(units)) if units.size else 0.0
                if within.all():
                    value = np.array(recorded, dtype=float)
                else:
                    k = np.unravel_index(int(np.argmax(np.where(within, -np.inf, gap - allowed))),
                                         value.shape)
                    index = ",".join(str(int(i)) for i in k)
                    self.changed.append(
                        f"{name}[{index}]: recorded {float(recorded[k])!r}, recomputed "
                        f"{float(raw[k])!r} (difference {float(gap[k]):.3g}, tolerance "
                        f"{float(allowed[k]):.3g}); {int((~within).sum())} of {within.size} "
                        "values differ")
        self.entries[name] = value
        return value.copy()

    def dump(self) -> bytes:
        """The ``numbers.json`` of :attr:`entries`: one line per array, values in shortest
        round-trip form."""
        lines = [f'{{"format": {json.dumps(FORMAT)}, "digits": {DIGITS}, "numbers": {{']
        items = sorted(self.entries.items())
        for i, (name, value) in enumerate(items):
            record = {"shape": list(value.shape), "values": [float(v) for v in value.ravel()]}
            lines.append(f"{json.dumps(name)}: {json.dumps(record, allow_nan=False)}"
                         + ("," if i + 1 < len(items) else ""))
        lines.append("}}")
        return ("\n".join(lines) + "\n").encode()


_ACTIVE: contextvars.ContextVar[Ledger | None] = contextvars.ContextVar("ledger", default=None)


def _settle(name, raw, result, unit, rtol) -> np.ndarray:
    ledger = _ACTIVE.get()
    if name is None or ledger is None:
        return result
    return ledger.settle(name, raw, result, np.asarray(unit, dtype=float), rtol)


@contextlib.contextmanager
def recording(reference: Mapping[str, np.ndarray] | None = None) -> Iterator[Ledger]:
    """Within the block, named roundings are recorded in (and settled against) a new ledger."""
    ledger = Ledger(dict(reference or {}))
    token = _ACTIVE.set(ledger)
    try:
        yield ledger
    finally:
        _ACTIVE.reset(token)


def parse(data: bytes, where: str = LEDGER_FILE) -> dict[str, np.ndarray]:
    """The arrays of a ``numbers.json`` (:meth:`Ledger.dump`).

    Raises
    ------
    ValidationError
        ``data`` is not a ledger of this format and ``DIGITS``.
    """
    problem = None
    try:
        document = json.loads(data)
    except (ValueError, UnicodeDecodeError) as error:
        document, problem = None, f"is not JSON ({error})"
    if problem is None and not (isinstance(document, dict) and document.get("format") == FORMAT
                                and document.get("digits") == DIGITS
                                and isinstance(document.get("numbers"), dict)):
        problem = f"is not a {FORMAT!r} ledger of {DIGITS} digits"
    numbers = {}
    for name, record in (document or {}).get("numbers", {}).items() if problem is None else ():
        try:
            shape = tuple(int(s) for s in record["shape"])
            values = np.array(record["values"], dtype=float)
            if values.size != math.prod(shape) or not np.all(np.isfinite(values)):
                raise ValueError
            numbers[name] = values.reshape(shape)
        except (KeyError, TypeError, ValueError):
            problem = f"has a malformed entry {name!r}"
            break
    if problem is not None:
        raise ValidationError(where, problem, f"the {LEDGER_FILE} pjnn_sym wrote (regenerate "
                              "into an empty folder to start a new record)")
    return numbers


def load(folder: str | Path) -> dict[str, np.ndarray]:
    """The record in ``folder/numbers.json``, or an empty one when the folder has none."""
    path = Path(folder) / LEDGER_FILE
    if not path.is_file():
        return {}
    return parse(path.read_bytes(), str(path))
