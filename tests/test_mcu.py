"""A real microcontroller target : the float build of the shipped cart-pendulum
controller cross-compiled for a Cortex-M4F (Debian's gcc-arm-none-eabi with newlib) and its
closed-loop demo run under QEMU's mps2-an386 board, with semihosting for the output.

Skipped, with the reason, where the cross compiler, newlib or QEMU are absent (``.ci/run``
installs them: ``apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm``).
"""

from __future__ import annotations

import re
import shutil
import struct
import subprocess
import time
from importlib import resources

import numpy as np
import pytest

from pjnn_sym import codegen, mcu
from pjnn_sym.single import MATH_FUNCTIONS, single_precision

NAME = "cart_pendulum"
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-size", "arm-none-eabi-objdump",
         "qemu-system-arm", "make", "cc")
INSTALL = "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"


def _missing() -> str | None:
    absent = [tool for tool in TOOLS if shutil.which(tool) is None]
    if absent:
        return f"not on PATH: {', '.join(absent)} (Debian: {INSTALL})"
    libm = subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
                           "-mfpu=fpv4-sp-d16", "-print-file-name=libm.a"],
                          capture_output=True, text=True).stdout.strip()
    if "/" not in libm:
        return f"newlib for arm-none-eabi is not installed (Debian: {INSTALL})"
    return None


MISSING = _missing()
needs_tools = pytest.mark.skipif(MISSING is not None, reason=f"Cortex-M4F toolchain: {MISSING}")

# What a single-precision-only ELF must not contain (defined or referenced):
# - a double-precision libm function: the names of C99 <math.h> without the f suffix, and sincos;
# - a double soft-float helper of the ARM run-time ABI: __aeabi_d* (dadd, dsub, drsub, dmul,
#   ddiv, drdiv, dneg, dcmp*, d2f, d2iz, d2uiz, d2lz, d2ulz) and __aeabi_*2d (f2d, i2d, ui2d,
#   l2d, ul2d); and their libgcc names (__adddf3, __muldf3, __extendsfdf2, __fixunsdfsi,
#   __truncdfsf2, __floatsidf, ...);
# - the long-long float conversions (__aeabi_f2lz, __aeabi_f2ulz, __aeabi_l2f, __aeabi_ul2f;
#   libgcc's __fixsfdi, __fixunssfdi, __floatdisf, __floatundisf),
#   which libgcc implements through double arithmetic (hence casadi_int=int in the Makefile);
# - a double-precision VFP instruction (.f64) in the disassembly.
DOUBLE_MATH = MATH_FUNCTIONS | {"sincos"}
DOUBLE_HELPER = re.compile(r"^__aeabi_(d[a-z0-9]+|[a-z]+2d|f2u?lz|u?l2f)$"
                           r"|^__[a-z]+df[23]$|^__truncdfsf2$|^__fix(uns)?df[sdt]i$"
                           r"|^__float(un)?[sdt]idf$|^__fix(uns)?sfdi$|^__float(un)?disf$")

# bounds: measured on QEMU 4.26e-3 rad RMS over [3, 6] s (the cart on its rail: the outer loop's
# lean corrects the cart's departure from the plan through the pole; 9.46e-4 without it) and a
# peak force of 4.12 N (the paper's ~4.3 N)
RMS_BOUND = 6e-3
TAU_BOUND = 10.0
# MCU vs the host float build of the same main.c: the same noise bits (a portable generator);
# only the libm (newlib vs glibc sinf/cosf/tanhf, within an ulp or two) differs. Measured:
# max |dx| at the 1 s checkpoints 2.9e-6 (m, rad, m/s, rad/s), |dtau| 6.8e-5 N, RMS 2.3e-5
# relative; the bounds leave a factor of 150-400
STATE_TOLERANCE = 1e-3
TAU_TOLERANCE = 1e-2
RMS_TOLERANCE = 1e-2
# the controller must fit a common Cortex-M4F part (e.g. 512 KiB flash, 128 KiB RAM)
CONTROLLER_FLASH_BOUND = 256 * 1024
CONTROLLER_RAM_BOUND = 16 * 1024
TIMEOUT_S = 60


@pytest.fixture(scope="module")
def folder(builds):
    return codegen.generate(builds[NAME])


def test_mcu_files_are_deterministic_and_sized_from_the_functions(folder):
    files = mcu.mcu_files(folder)
    assert files == mcu.mcu_files(folder)
    assert set(files) == {"startup.S", "mps2_an386.ld", "demo_config.h", "main.c",
                          "footprint.c", "Makefile"}
    config = files["demo_config.h"].decode()
    functions = {fn.name(): fn for fn in folder.functions}
    used = [functions[f"{NAME}_{s}"] for s in ("controller_init", "controller_step", "plant_step")]
    for key in ("arg", "res", "iw", "w"):
        size = max(1, max(getattr(fn, f"sz_{key}")() for fn in used))
        assert f"#define DEMO_SZ_{key.upper()} {size}\n" in config
    assert "#define DEMO_NXC 152" in config and "sinf(t)" in config
    for text in files.values():
        assert b"malloc" not in text and b"/tmp" not in text


def test_design_independent_files_are_their_templates(folder):
    """startup.S, the linker script, main.c and footprint.c are the same bytes for every design:
    the templates of templates/mcu/ as they are; the design is all in demo_config.h."""
    files = mcu.mcu_files(folder)
    templates = resources.files("pjnn_sym").joinpath("templates", "mcu")
    for path in ("startup.S", "mps2_an386.ld", "main.c", "footprint.c"):
        assert files[path] == templates.joinpath(path).read_bytes(), path
        assert NAME.encode() not in files[path], path
    assert f'#define DEMO_NAME "{NAME}"'.encode() in files["demo_config.h"]
    assert f"NAME := {NAME}\n".encode() in files["Makefile"]


@pytest.fixture(scope="module")
def built(folder, tmp_path_factory):
    """The generated C (single precision) and the MCU files, built for the MCU and the host."""
    root = tmp_path_factory.mktemp("mcu") / NAME
    (root / "mcu").mkdir(parents=True)
    for suffix in (".c", ".h"):
        text = folder.files[NAME + suffix].decode()
        (root / f"{NAME}{suffix}").write_text(single_precision(text))
    for path, data in mcu.mcu_files(folder).items():
        (root / "mcu" / path).write_bytes(data)
    start = time.perf_counter()
    result = subprocess.run(["make", "-j2", "-C", str(root / "mcu"), "all", "host"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "warning" not in result.stderr, result.stderr
    print(f"\nMCU and host builds: {time.perf_counter() - start:.1f} s")
    return root / "mcu"


def _symbols(elf):
    out = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


@needs_tools
@pytest.mark.parametrize("elf", ["demo.elf", "footprint_controller.elf"])
def test_elf_is_single_precision_only(built, elf):
    symbols = _symbols(built / elf)
    assert {"sinf", "cosf", "tanhf"} & symbols, "the controller's float libm calls are missing"
    assert not symbols & DOUBLE_MATH, f"double libm functions: {sorted(symbols & DOUBLE_MATH)}"
    helpers = sorted(s for s in symbols if DOUBLE_HELPER.match(s))
    assert helpers == [], f"double soft-float helpers: {helpers}"
    disassembly = subprocess.run(["arm-none-eabi-objdump", "-d", str(built / elf)],
                                 capture_output=True, text=True, check=True).stdout
    assert ".f64" not in disassembly


def _size(elf):
    out = subprocess.run(["arm-none-eabi-size", str(elf)], capture_output=True, text=True,
                         check=True).stdout.splitlines()[1].split()
    text, data, bss = (int(v) for v in out[:3])
    return {"flash": text + data, "ram": data + bss, "text": text, "data": data, "bss": bss}


def _parse(output: str) -> dict:
    """``key v1 v2 ... | bits b1 b2 ...`` lines -> key -> list of exact floats (from the bits);
    ``key value`` lines -> key -> str. Checkpoint lines accumulate in a list."""
    parsed = {"t_x_tau": []}
    for line in output.splitlines():
        if " | bits " in line:
            key = line.split()[0]
            values = [struct.unpack(">f", bytes.fromhex(b))[0]
                      for b in line.split(" | bits ")[1].split()]
            if key == "t_x_tau":
                parsed[key].append(values)
            else:
                parsed[key] = values
        elif line.strip():
            key, _, value = line.partition(" ")
            parsed[key] = value
    return parsed


def _run(command, cwd):
    """Run with a timeout; the output is stdout then stderr (QEMU writes the semihosting
    console to stderr)."""
    start = time.perf_counter()
    result = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S)
    result.stdout, result.stderr = result.stdout + result.stderr, ""
    return result, time.perf_counter() - start


@pytest.fixture(scope="module")
def runs(built):
    qemu, qemu_s = _run([*mcu.QEMU_COMMAND, "demo.elf"], built)
    host, host_s = _run(["./demo_host"], built)
    print(f"\nQEMU run {qemu_s:.2f} s, host run {host_s:.2f} s\n--- QEMU output ---\n"
          f"{qemu.stdout}")
    return qemu, host


@needs_tools
def test_controller_flash_and_ram(built, runs):
    """The controller's cost: the footprint ELF with controller_init and controller_step minus
    the one with the start-up only (flash = text + data, static RAM = data + bss), plus the
    stack the demo measured at its first controller_step (a painted stack)."""
    base, controller, demo = (_size(built / f) for f in ("footprint_base.elf",
                                                         "footprint_controller.elf", "demo.elf"))
    flash = controller["flash"] - base["flash"]
    ram = controller["ram"] - base["ram"]
    stack = int(_parse(runs[0].stdout)["stack_bytes_controller"])
    tables = sum(int(size, 16) for size, name in re.findall(
        r"^[0-9a-f]+ ([0-9a-f]+) [rRtT] (\w+_c\d+)$", subprocess.run(
            ["arm-none-eabi-nm", "-S", str(built / "footprint_controller.elf")],
            capture_output=True, text=True, check=True).stdout, re.MULTILINE))
    summary = (f"controller: flash {flash} B (of which constant tables {tables} B), static RAM "
               f"{ram} B, stack {stack} B; whole demo ELF: flash {demo['flash']} B, RAM "
               f"{demo['ram']} B (text {demo['text']}, data {demo['data']}, bss {demo['bss']}, "
               f"of which the reserved stack 65536), stack used "
               f"{_parse(runs[0].stdout)['stack_bytes_total']} B")
    print("\n" + summary)
    assert 0 < flash < CONTROLLER_FLASH_BOUND, summary
    assert 0 < ram + stack < CONTROLLER_RAM_BOUND, summary


@needs_tools
def test_emulated_run_tracks(runs):
    qemu, _ = runs
    assert qemu.returncode == 0, f"status {qemu.returncode}\n{qemu.stdout}{qemu.stderr}"
    out = _parse(qemu.stdout)
    assert out["status"] == "OK" and out["periods"] == "6000", qemu.stdout
    rms, tau = out["rms_passive_error_second_half"][0], out["max_abs_tau"][0]
    assert rms < RMS_BOUND, qemu.stdout
    assert tau < TAU_BOUND, qemu.stdout
    assert len(out["t_x_tau"]) == 6


@needs_tools
def test_emulated_run_agrees_with_host_float_build(runs):
    qemu, host = runs
    assert host.returncode == 0, host.stdout + host.stderr
    a, b = _parse(qemu.stdout), _parse(host.stdout)
    assert b["status"] == "OK"
    mcu_rows, host_rows = np.array(a["t_x_tau"]), np.array(b["t_x_tau"])
    assert mcu_rows.shape == host_rows.shape
    assert np.array_equal(mcu_rows[:, 0], host_rows[:, 0])  # the same checkpoints
    state = float(np.max(np.abs(mcu_rows[:, 1:5] - host_rows[:, 1:5])))
    force = float(np.max(np.abs(mcu_rows[:, 5:] - host_rows[:, 5:])))
    rms_a, rms_b = a["rms_passive_error_second_half"][0], b["rms_passive_error_second_half"][0]
    relative = abs(rms_a - rms_b) / rms_b
    print(f"\nMCU vs host float: max |dx| {state:.3g}, max |dtau| {force:.3g} N at the "
          f"checkpoints, RMS {rms_a:.6g} vs {rms_b:.6g} rad (relative {relative:.2g}), "
          f"max |tau| {a['max_abs_tau'][0]:.6g} vs {b['max_abs_tau'][0]:.6g} N")
    assert state < STATE_TOLERANCE, (state, qemu.stdout, host.stdout)
    assert force < TAU_TOLERANCE, (force, qemu.stdout, host.stdout)
    assert relative < RMS_TOLERANCE, (rms_a, rms_b)
