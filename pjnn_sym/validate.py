"""Small validation helpers with named messages (one place, used by every stage).

Each helper returns the value converted to its canonical form (float, tuple, numpy array) or
raises :class:`~pjnn_sym.errors.ValidationError` naming the field.
"""

from __future__ import annotations

import keyword
import math
import re
from collections.abc import Iterable, Mapping

import numpy as np

from .errors import ValidationError

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
MAX_NAME_LENGTH = 32  # characters: a design name prefixes C symbols of up to 30 more
C_KEYWORDS = frozenset((
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Alignas _Alignof _Atomic _Bool _Complex _Generic "
    "_Imaginary _Noreturn _Static_assert _Thread_local").split())
C_HEADERS = frozenset((  # <name>.h beside a C standard header would shadow it on the include path
    "assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal "
    "stdalign stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath "
    "threads time uchar wchar wctype").split())
RESERVED_FILES = frozenset(  # file names Windows refuses, whatever the case
    ["con", "prn", "aux", "nul"] + [f"{p}{i}" for p in ("com", "lpt") for i in range(1, 10)])
NAME_RULE = (f"1 to {MAX_NAME_LENGTH} characters: a letter, then letters, digits and single '_' "
             "(no leading, trailing or double '_'); not a C or Python keyword, not the name of "
             "a C standard header (math, string, ...) or a reserved file name (con, nul, ...)")


def name_problem(value: object) -> str | None:
    """What breaks the name rule (:data:`NAME_RULE`) in ``value``, or None if it obeys it."""
    if not isinstance(value, str):
        return f"{value!r} is not a string"
    if not value:
        return "is empty"
    if len(value) > MAX_NAME_LENGTH:
        return f"{value[:12]!r}... has {len(value)} characters"
    if not _NAME.fullmatch(value):
        bad = sorted({c for c in value if not (c.isascii() and (c.isalnum() or c == "_"))})
        if bad:
            return f"{value!r} contains {', '.join(map(repr, bad))}"
        return f"{value!r} does not start with a letter"
    if value.endswith("_") or "__" in value:
        return f"{value!r} has a trailing or double '_'"
    if value in C_KEYWORDS or keyword.iskeyword(value):
        return f"{value!r} is a C or Python keyword"
    if value.lower() in C_HEADERS:
        return f"{value!r} is the name of a C standard header ({value.lower()}.h)"
    if value.lower() in RESERVED_FILES:
        return f"{value!r} is a reserved file name"
    return None


def check_identifier(name: str, value: object) -> str:
    """A name for a design, link, joint or the CLI's ``--name``: :data:`NAME_RULE` (it becomes
    a C prefix, a file and folder name, a Python keyword argument and a CSV column)."""
    problem = name_problem(value)
    if problem is not None:
        raise ValidationError(name, problem, NAME_RULE)
    return value  # type: ignore[return-value]


def check_real(name: str, value: object) -> float:
    """A finite real number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValidationError(name, f"{value!r} is not a real number", "a finite real number")
    value = float(value)
    if not math.isfinite(value):
        raise ValidationError(name, f"{value!r} is not finite", "a finite real number")
    return value


def check_bool(name: str, value: object) -> bool:
    """``True`` or ``False`` (not 0, 1 or a string)."""
    if not isinstance(value, bool):
        raise ValidationError(name, f"{value!r} is not a bool", "True or False")
    return value


def check_positive(name: str, value: object, unit: str = "") -> float:
    """A finite real number > 0."""
    value = check_real(name, value)
    if value <= 0.0:
        suffix = f" {unit}" if unit else ""
        raise ValidationError(name, f"{value!r}{suffix} is not positive", f"a value > 0{suffix}")
    return value


def check_array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """A finite real array of exactly ``shape`` (returned as a new float64 array)."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValidationError(name, f"{value!r} is not a numeric array",
                              f"a finite real array of shape {shape}") from None
    if array.shape != shape:
        raise ValidationError(name, f"has shape {array.shape}", f"shape {shape}")
    if not np.all(np.isfinite(array)):
        raise ValidationError(name, f"has non-finite entries {array.tolist()}",
                              "finite real entries")
    return array


def check_symmetric(name: str, value: object, n: int, rtol: float = 1e-12) -> np.ndarray:
    """A finite real symmetric ``n × n`` matrix (returned symmetrised exactly)."""
    matrix = check_array(name, value, (n, n))
    scale = max(float(np.max(np.abs(matrix))), 1e-300)
    asym = float(np.max(np.abs(matrix - matrix.T)))
    if asym > rtol * scale:
        raise ValidationError(name, f"is not symmetric (max |A - A^T| = {asym:.3g})",
                              f"a symmetric {n}x{n} matrix")
    return 0.5 * (matrix + matrix.T)


def check_spd(name: str, value: object, n: int, semidefinite: bool = False,
              rtol: float = 1e-12) -> np.ndarray:
    """A symmetric positive definite (or, with ``semidefinite``, PSD) ``n × n`` matrix."""
    matrix = check_symmetric(name, value, n, rtol)
    eigenvalues = np.linalg.eigvalsh(matrix)
    scale = max(float(np.max(np.abs(eigenvalues))), 1e-300)
    lowest = float(eigenvalues[0])
    if semidefinite:
        if lowest < -rtol * scale * 10:
            raise ValidationError(name, f"is not positive semi-definite (eigenvalues "
                                  f"{np.array2string(eigenvalues, precision=4)})",
                                  f"a symmetric positive semi-definite {n}x{n} matrix")
    elif lowest <= rtol * scale * 10 or scale <= 1e-300:
        raise ValidationError(name, f"is not positive definite (eigenvalues "
                              f"{np.array2string(eigenvalues, precision=4)})",
                              f"a symmetric positive definite {n}x{n} matrix")
    return matrix


def check_choice(name: str, value: object, choices: Iterable[str]) -> str:
    """One of a fixed set of strings."""
    choices = tuple(choices)
    if not isinstance(value, str):
        raise ValidationError(name, f"{value!r} is not a string",
                              "one of " + ", ".join(repr(c) for c in choices))
    if value not in choices:
        raise ValidationError(name, f"{value!r} is not a known option",
                              "one of " + ", ".join(repr(c) for c in choices))
    return value  # type: ignore[return-value]


def check_options(name: str, options: Mapping[str, object], allowed: Iterable[str]) -> dict:
    """Reject unknown keys of an option mapping (and anything that is not a mapping)."""
    allowed = tuple(allowed)
    if not isinstance(options, Mapping):
        raise ValidationError(name, f"{options!r} is not a mapping",
                              "a dict with keys among " + ", ".join(map(repr, allowed)))
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValidationError(name, "unknown option(s) " + ", ".join(map(repr, unknown)),
                              "options among " + ", ".join(map(repr, allowed)))
    return dict(options)


def check_gains(name: str, value: object, n: int, unit: str) -> np.ndarray:
    """``n`` finite gains >= 0 (e.g. the per-joint noise gains of the plant stepper)."""
    gains = check_array(name, value, (n,))
    if np.any(gains < 0):
        raise ValidationError(name, f"{gains.tolist()} has negative entries",
                              f"{n} values >= 0 ({unit}), one per joint")
    return gains
