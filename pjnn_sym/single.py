"""Single precision for CasADi-generated C: ``-Dcasadi_real=float`` then computes in float only.

CasADi's C generator writes its numbers as unsuffixed decimal constants
(``2.5000000000000000e-01``), which C types ``double``, and calls the ``double`` functions of ``<math.h>`` (``sin``, ``tanh``,
``sqrt``, ``fmax`` ...). Compiled with ``casadi_real`` defined as ``float``, ``a0*2.5e-01`` then
converts ``a0`` to double, multiplies in double and rounds back, and ``sin(a0)`` calls the double
``sin``. On a microcontroller with a single-precision FPU only (Cortex-M4F) every such operation
becomes a software-emulated double helper (``__aeabi_dmul``, ``__aeabi_f2d``, ...) and a double
libm call: several times slower and larger, although the result is rounded to float anyway.

:func:`single_precision` rewrites the source so that the type of every operation follows
``casadi_real``, and leaves the double build's arithmetic exactly as it was.
"""

from __future__ import annotations

import re

__all__ = ["single_precision", "MATH_FUNCTIONS"]

CAST = "(casadi_real)"
SELECT = "CASADI_REAL_FN"

# the real functions of C99 <math.h> (7.12) whose float version is the name with an 'f' suffix
MATH_FUNCTIONS = frozenset("""
    acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh
    exp exp2 expm1 frexp ilogb ldexp log log10 log1p log2 logb modf scalbn scalbln
    cbrt fabs hypot pow sqrt erf erfc lgamma tgamma ceil floor nearbyint rint lrint llrint
    round lround llround trunc fmod remainder remquo copysign nextafter nexttoward
    fdim fmax fmin fma
""".split())

# One lexical element of C at a time, so that numbers and calls are only ever seen in code:
# comments, string and character literals and preprocessor directives are skipped whole;
# identifiers are consumed whole (``a1e5`` is a name, not a number); a pp-number (C99 6.4.8)
# is consumed whole (``1e-5``, ``0x1p3``, ``10LL``) and classified afterwards.
_TOKEN = re.compile(r"""
    (?P<skip>
        //[^\n]*                                   # line comment
      | /\*.*?\*/                                  # block comment
      | "(?:\\.|[^"\\\n])*"                        # string literal
      | '(?:\\.|[^'\\\n])*'                        # character literal
      | ^[ \t]*\#(?:\\\n|[^\n])*                   # preprocessor directive (with continuations)
    )
  | (?P<name>[A-Za-z_]\w*)
  | (?P<number>\.?\d(?:[eEpP][+-]|[\w.])*)
""", re.VERBOSE | re.DOTALL | re.MULTILINE)
_CALL = re.compile(r"[ \t]*\(")

# a floating constant without suffix: decimal with a '.' or an exponent, or hexadecimal with 'p'
_UNSUFFIXED_FLOAT = re.compile(r"""
    (?: \d+\.\d*(?:[eE][+-]?\d+)? | \.\d+(?:[eE][+-]?\d+)? | \d+[eE][+-]?\d+
      | 0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)[pP][+-]?\d+ )\Z
""", re.VERBOSE)

# the initializer of a constant table: ``static const casadi_real casadi_c0[26406] = {...};``
_CONSTANT_TABLE = re.compile(r"^static const casadi_real \w+\[\d+\] =\s*\{[^{}]*\};",
                             re.MULTILINE)

# CasADi's default for casadi_real, after which the selection of the functions goes
_REAL_DEFAULT = re.compile(r"^#ifndef casadi_real\n#define casadi_real double\n#endif\n",
                           re.MULTILINE)

_SELECTION = f"""
/* Single precision (pjnn_sym.single): the math functions follow casadi_real, sin when it is
   double, sinf when it is float (detected when casadi_real is the single token float; define
   CASADI_REAL_IS_FLOAT to 1 or 0 to decide otherwise). Constants are cast to casadi_real. */
#ifndef CASADI_REAL_IS_FLOAT
#define CASADI_REAL_IS_float 1
#define CASADI_REAL_PASTE(a, b) a ## b
#define CASADI_REAL_IS(type) CASADI_REAL_PASTE(CASADI_REAL_IS_, type)
#if CASADI_REAL_IS(casadi_real)
#define CASADI_REAL_IS_FLOAT 1
#else
#define CASADI_REAL_IS_FLOAT 0
#endif
#endif
#if CASADI_REAL_IS_FLOAT
#define {SELECT}(name) name ## f
#else
#define {SELECT}(name) name
#endif
"""


def single_precision(source: str) -> str:
    """Make CasADi-generated C compute in ``casadi_real`` throughout.

    Two rewrites, both invisible in the default ``casadi_real = double`` build (the same
    tokens after preprocessing, hence the same object code and bit-for-bit the same results):

    1. Every unsuffixed floating constant in code gets a cast, ``2.5e-01`` becoming
       ``(casadi_real)2.5e-01``. In the double build the cast is the identity on a ``double``
       constant. In the float build it rounds the constant to float at compile time, so
       ``a0*(casadi_real)2.5e-01`` is a float multiplication. Integer constants (sparsity
       patterns, indices, sizes, ``199901L``) are left alone, and so are names that contain
       digits (``a1e5``), comments, strings and preprocessor lines. The constant tables
       (``static const casadi_real casadi_c0[n] = {...};``) are left as they are: their
       entries are converted to ``casadi_real`` at compile time and hold no operation, and a
       cast on each of their tens of thousands of entries would only enlarge the file.
    2. Every call of a real function of ``<math.h>`` (:data:`MATH_FUNCTIONS`), ``sin(a0)``,
       becomes ``CASADI_REAL_FN(sin)(a0)``, a macro defined once after CasADi's default for
       ``casadi_real``: it is ``sin`` when ``casadi_real`` is ``double`` and ``sinf`` when it
       is ``float``, chosen by the preprocessor (the token ``casadi_real`` expands to is pasted
       onto ``CASADI_REAL_IS_``; only ``CASADI_REAL_IS_float`` is defined, as 1). Unlike C99
       ``<tgmath.h>``, this needs no complex functions from the C library (newlib's
       ``<tgmath.h>`` with GCC does not compile: it lacks ``csinl``, ``ctanhl`` ...) and an
       integer argument does not select the double function. A ``casadi_real`` of more than
       one token (``long double``) needs ``-DCASADI_REAL_IS_FLOAT=0``; a typedef name keeps
       the double functions unless ``-DCASADI_REAL_IS_FLOAT=1``.

    Parameters
    ----------
    source : str
        A C source (or header) written by ``casadi.CodeGenerator``.

    Returns
    -------
    str
        The rewritten source. The function is pure and idempotent: a second application
        changes nothing.

    Raises
    ------
    ValueError
        If the source calls a math function but lacks CasADi's ``#ifndef casadi_real`` default.

    Notes
    -----
    Check a float build with ``gcc -Dcasadi_real=float -Wdouble-promotion -Wfloat-conversion``:
    the first flags a float widened to double to meet a double operand, the second a double
    narrowed into a float (a double function's result); only the constant tables' compile-time
    conversions remain. Constants that already carry a suffix (``1.5f``, ``1.5L``) are not
    touched: CasADi does not write them.
    """
    tables = [m.span() for m in _CONSTANT_TABLE.finditer(source)]
    pieces, position, table, calls = [], 0, 0, 0
    for match in _TOKEN.finditer(source):
        name, number = match.group("name"), match.group("number")
        start, end = match.span()
        if name is not None:
            if name in MATH_FUNCTIONS and _CALL.match(source, end) \
                    and not source.endswith(SELECT + "(", 0, start):
                pieces += [source[position:start], f"{SELECT}({name})"]
                position = end
                calls += 1
            continue
        if number is None or not _UNSUFFIXED_FLOAT.match(number):
            continue
        while table < len(tables) and tables[table][1] <= start:
            table += 1
        if table < len(tables) and tables[table][0] <= start:
            continue  # inside a constant table
        if source.endswith(CAST, 0, start):
            continue  # cast already (idempotence)
        pieces += [source[position:start], CAST]
        position = start
    pieces.append(source[position:])
    result = "".join(pieces)
    if f"#define {SELECT}(name)" in result or (calls == 0 and SELECT + "(" not in result):
        return result  # selection defined already (idempotence), or not needed
    default = _REAL_DEFAULT.search(result)
    if default is None:
        raise ValueError("single_precision: math calls but no '#ifndef casadi_real' default: "
                         "not a CasADi-generated source")
    return result[:default.end()] + _SELECTION + result[default.end():]
