"""Single precision: ``single_precision`` makes the ``-Dcasadi_real=float``
build compute in float throughout, and leaves the double build exactly as it was."""

from __future__ import annotations

import ctypes
import re
import subprocess

import casadi as ca
import numpy as np
import pytest

from conftest import DESIGNS
from pjnn_sym import codegen
from pjnn_sym.single import MATH_FUNCTIONS, single_precision

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
FLOAT = ["-Dcasadi_real=float"]
# what the float object may call: float libm, string.h; never a double function
DOUBLE_FUNCTIONS = MATH_FUNCTIONS | {"sincos"}
FLOAT_FUNCTIONS = {f + "f" for f in DOUBLE_FUNCTIONS} | {"memset", "memcpy", "memmove"}


@pytest.fixture(scope="module")
def sources(builds):
    """name -> (CasADi's C, the single-precision C, header, functions); the generated folder's C
    is the single-precision one."""
    out = {}
    for name, b in builds.items():
        folder = codegen.generate(b)
        source, header = codegen.emit_c(name, folder.functions, "", single=False)
        single = single_precision(source)
        assert single != source
        assert folder.files[f"{name}.c"].decode().endswith(single)
        out[name] = (source, single, header, folder.functions)
    return out


def _write(directory, name, source, header):
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"{name}.c").write_text(source)
    (directory / f"{name}.h").write_text(header)
    return directory / f"{name}.c"


def _compile(path, flags, output, compiler="gcc"):
    return subprocess.run([compiler, *flags, "-c", path.name, "-o", str(output)],
                          cwd=path.parent, capture_output=True, text=True)


def _undefined(obj):
    lines = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True,
                           check=True).stdout.split()
    return {s for s in lines if s != "U"}


def test_rewrites_constants_and_calls_in_code_only():
    source = "\n".join([
        "#include <math.h>",
        "#ifndef casadi_real",
        "#define casadi_real double",
        "#endif",
        "#if __STDC_VERSION__ < 199901L",
        "#define X 1.5",
        "#endif",
        "/* 2.5 sin(x) */ // 3.5e-1 cos(x)",
        'static const char *s = "4.5 sin(x)";',
        "static const casadi_int casadi_s0[3] = {2, 1, 10};",
        "static const casadi_real casadi_c0[3] = \n  {1.5, -2.5e-01, 0.};",
        "casadi_real f(casadi_real a1e5, casadi_real x) {",
        "  casadi_real a0;",
        "  a0=(a1e5*2.5000000000000000e-01);",
        "  a0=-4.0e+00+.5+1e-3+0x1.8p1+1.f+2.5L+10LL+7+'1';",
        "  a0=sin(a0)+cos (x)+casadi_sin(x)+sinh_x(x)+tanh(sqrt(fabs(a0)));",
        "  return a0;",
        "}",
    ]) + "\n"
    out = single_precision(source)
    assert single_precision(out) == out  # idempotent
    body = out[out.index("casadi_real f("):]
    assert "a0=(a1e5*(casadi_real)2.5000000000000000e-01);" in body
    assert ("a0=-(casadi_real)4.0e+00+(casadi_real).5+(casadi_real)1e-3+(casadi_real)0x1.8p1"
            "+1.f+2.5L+10LL+7+'1';") in body
    assert ("a0=CASADI_REAL_FN(sin)(a0)+CASADI_REAL_FN(cos) (x)+casadi_sin(x)+sinh_x(x)"
            "+CASADI_REAL_FN(tanh)(CASADI_REAL_FN(sqrt)(CASADI_REAL_FN(fabs)(a0)));") in body
    head = out[:out.index("casadi_real f(")]
    for kept in ("#define X 1.5", "/* 2.5 sin(x) */ // 3.5e-1 cos(x)", '"4.5 sin(x)"',
                 "{2, 1, 10}", "{1.5, -2.5e-01, 0.}", "#if __STDC_VERSION__ < 199901L"):
        assert kept in head
    assert out.count("#define CASADI_REAL_FN(name) name ## f") == 1
    assert out.index("#define casadi_real double") < out.index("#ifndef CASADI_REAL_IS_FLOAT")
    with pytest.raises(ValueError, match="casadi_real"):
        single_precision("double f(double x) { return sin(x); }\n")


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_double_build_is_the_same_object_code(sources, tmp_path, name):
    """Bit-for-bit the same double build: compiled from the same file name, the object files of
    CasADi's C and of the rewritten C are identical (the casts and the selected names vanish in
    preprocessing)."""
    source, single, header, _ = sources[name]
    objects = []
    for tag, text in (("casadi", source), ("single", single)):
        path = _write(tmp_path / tag, name, text, header)
        result = _compile(path, ["-std=c99", "-O2"], path.with_suffix(".o"))
        assert result.returncode == 0, result.stderr
        objects.append(path.with_suffix(".o").read_bytes())
    assert objects[0] == objects[1], f"{name}: the double build's object code changed"


_TABLE = re.compile(r"^(static const casadi_real \w+\[\d+\] =\s*)\{[^{}]*\};", re.MULTILINE)


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
def test_float_build_has_no_double_operation(sources, tmp_path, name):
    """The float build: ``-Wdouble-promotion`` (a float widened to meet a double operand) and
    ``-Wfloat-conversion`` (a double narrowed to float, e.g. the result of ``sin``) are silent
    once the constant tables, whose entries are converted at compile time, are emptied; the
    object calls float libm functions only (``sinf``, ``tanhf`` ...), none of ``sin``, ``cos``,
    ``sincos``, ``tanh``, ``sqrt``, ``fmax`` ... -- while CasADi's own C fails both checks."""
    source, single, header, _ = sources[name]
    flags = FLOAT + ["-std=c99", "-O2", "-Wdouble-promotion", "-Wfloat-conversion"]
    report = {}
    for tag, text in (("casadi", source), ("single", single)):
        path = _write(tmp_path / tag, name, _TABLE.sub(r"\1{0};", text), header)
        result = _compile(path, flags, path.with_suffix(".o"))
        assert result.returncode == 0, result.stderr
        warnings = re.findall(r"^.*warning: .*$", result.stderr, re.MULTILINE)
        report[tag] = (warnings, _undefined(path.with_suffix(".o")))
    warnings, undefined = report["single"]
    assert warnings == [], f"double operations left in the float build: {warnings[:10]}"
    assert undefined <= FLOAT_FUNCTIONS, undefined - FLOAT_FUNCTIONS
    original_warnings, original_undefined = report["casadi"]
    if original_undefined & DOUBLE_FUNCTIONS:  # the checks can fail: CasADi's C fails them
        assert original_warnings




def _shared_library(tmp_path, name, single, header, flags):
    path = _write(tmp_path, name, single, header)
    library = tmp_path / f"lib{name}.so"
    subprocess.run(["gcc", *STRICT, "-O2", "-fPIC", "-shared", *flags, path.name, "-o",
                    library.name, "-lm"], cwd=tmp_path, check=True, capture_output=True)
    return library


class _CFunction:
    """A CasADi-convention C function called through ctypes, in float or double."""

    def __init__(self, library, fn: ca.Function, real):
        self.c = getattr(library, fn.name())
        self.c.restype = ctypes.c_int
        self.real = real
        self.fn = fn
        self.arg = (ctypes.POINTER(real) * max(1, fn.sz_arg()))()
        self.res = (ctypes.POINTER(real) * max(1, fn.sz_res()))()
        self.iw = (ctypes.c_longlong * max(1, fn.sz_iw()))()
        self.w = (real * max(1, fn.sz_w()))()

    def __call__(self, *inputs):
        keep = []
        for i, value in enumerate(inputs):
            data = np.ravel(np.asarray(value, dtype=float), order="F")
            keep.append((self.real * data.size)(*data))
            self.arg[i] = ctypes.cast(keep[-1], ctypes.POINTER(self.real))
        outputs = [(self.real * self.fn.numel_out(i))() for i in range(self.fn.n_out())]
        for i, buffer in enumerate(outputs):
            self.res[i] = ctypes.cast(buffer, ctypes.POINTER(self.real))
        assert self.c(self.arg, self.res, self.iw, self.w, 0) == 0
        return [np.array(buffer[:], dtype=float) for buffer in outputs]


# the float closed loop against the double one, same seeded dW, 3 s of the shipped design from
# rest: measured max |x_float - x_double| 1.4e-6 (m, rad, m/s, rad/s), max |dtau| 5.5e-5 N, pole
# RMS over [1.5, 3] s 1.547e-2 both; the bounds leave a factor of 100 or more
LOOP_PERIODS = 3000
STATE_TOLERANCE = 2e-4
TAU_TOLERANCE = 1e-2  # N, of a peak force of ~4 N
RMS_TOLERANCE = 0.01  # relative


def test_float_closed_loop_agrees_with_double(builds, sources, tmp_path):
    name = "cart_pendulum"
    _, single, header, functions = sources[name]
    by_name = {fn.name(): fn for fn in functions}
    runs = {}
    for real, flags in ((ctypes.c_double, []), (ctypes.c_float, FLOAT)):
        library = ctypes.CDLL(str(_shared_library(tmp_path / real.__name__, name, single,
                                                  header, flags)))
        init, step, plant = (_CFunction(library, by_name[f"{name}_{s}"], real)
                             for s in ("controller_init", "controller_step", "plant_step"))
        dt = builds[name].controller.config.dt
        rng = np.random.default_rng(7)
        x, (xc0,) = np.zeros(4), init()
        assert np.allclose(xc0, builds[name].controller.xc0, rtol=1e-6)
        xc = builds[name].controller.start_state(x)  # the cart at rest: start from x
        xs, taus = [], []
        for k in range(LOOP_PERIODS):
            xc, tau = step(xc, x, k * dt)
            (x,) = plant(x, tau, rng.normal(0.0, np.sqrt(dt), 2))
            xs.append(x)
            taus.append(tau[0])
        t = dt * np.arange(1, LOOP_PERIODS + 1)
        error = np.array(xs)[:, 1] - np.pi / 30 * np.sin(t)
        rms = float(np.sqrt(np.mean(error[LOOP_PERIODS // 2:] ** 2)))
        runs[real] = (np.array(xs), np.array(taus), rms)
    (xd, taud, rmsd), (xf, tauf, rmsf) = runs[ctypes.c_double], runs[ctypes.c_float]
    state, force = float(np.max(np.abs(xf - xd))), float(np.max(np.abs(tauf - taud)))
    print(f"float vs double over {LOOP_PERIODS} periods: max |dx| {state:.3g}, max |dtau| "
          f"{force:.3g} N, pole RMS {rmsf:.4g} vs {rmsd:.4g} rad")
    # measured 1.55e-2 rad over [1.5, 3] s: from rest the outer loop leans the pole (up to 0.1
    # rad) to take the cart to the plan's velocity
    assert np.all(np.abs(xf[:, 1]) < 0.5) and rmsd < 3e-2
    assert state < STATE_TOLERANCE, state
    assert force < TAU_TOLERANCE, force
    assert abs(rmsf - rmsd) < RMS_TOLERANCE * rmsd, (rmsf, rmsd)
