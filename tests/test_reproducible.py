"""The reproducibility contract (docs/generated-folder.md, "The same bytes on every machine"):
the regeneration and certificate checks rerun in a child process whose numpy and OpenBLAS are
forced onto other code paths than this machine's default, and must give the committed bytes.

numpy: every SIMD target it dispatches to on this CPU is disabled (``NPY_DISABLE_CPU_FEATURES``),
so its loops run the baseline build. OpenBLAS (numpy's and scipy's): ``OPENBLAS_CORETYPE`` set
to the architecture's generic kernels. Measured on a 2-core AMD EPYC (AVX2, no AVX-512): the
generic OpenBLAS kernels move the LQR costate by up to 1.5e-9 (4.7e-9 relative), enough to flip
the 10th digit of 23 values of the cart-pendulum's table; the record of numbers keeps them.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
import sys

import pytest

from conftest import DESIGNS, ROOT

GENERIC_OPENBLAS = {"x86_64": "Prescott", "amd64": "Prescott", "aarch64": "ARMV8",
                    "arm64": "ARMV8"}

CHILD = r"""
import json, sys
from pathlib import Path
import numpy as np
from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
from pjnn_sym import codegen, ledger
from pjnn_sym.certify import certificate_key
from pjnn_sym.pipeline import build
from pjnn_sym.workflow import load_design

root = Path(sys.argv[1])
out = {"active": [f for f in __cpu_dispatch__ if __cpu_features__.get(f)], "designs": {}}
for name in sys.argv[2:]:
    committed = root / "generated" / name
    manifest = json.loads((committed / "manifest.json").read_text())
    b = build(load_design(root / "designs" / f"{name}.py"), ledger.load(committed))
    folder = codegen.generate(b, manifest.get("certificate"))
    stale = sorted(rel for rel, data in folder.files.items()
                   if not (committed / rel).is_file() or (committed / rel).read_bytes() != data)
    key = manifest["certificate"]["key"] if "certificate" in manifest else None
    out["designs"][name] = {
        "stale": stale, "changed": list(b.numbers_changed),
        "key_holds": key is None or certificate_key(b, codegen.generate(b)) == key}
print(json.dumps(out))
"""


def forced_dispatch() -> dict:
    """The environment of a child process on other code paths: numpy's dispatched SIMD targets
    of this CPU disabled, OpenBLAS on its generic kernels."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    env = dict(os.environ)
    active = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    if active:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(active)
    generic = GENERIC_OPENBLAS.get(platform.machine().lower())
    if generic:
        env["OPENBLAS_CORETYPE"] = generic
    return env


CORE_PROBE = r"""
import ctypes, json
import numpy, scipy.linalg
from numpy._core._multiarray_umath import __cpu_dispatch__ as d, __cpu_features__ as f
cores = {}
for line in open("/proc/self/maps"):
    path = line.split()[-1]
    if "openblas" in path.lower() and path not in cores:
        lib = ctypes.CDLL(path)
        for symbol in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename",
                       "openblas_get_corename64_", "openblas_get_corename"):
            get = getattr(lib, symbol, None)
            if get is not None:
                get.restype = ctypes.c_char_p
                cores[path] = get().decode()
                break
print(json.dumps({"active": sum(bool(f.get(x)) for x in d), "cores": cores}))
"""


def _probe(env: dict) -> dict:
    child = subprocess.run([sys.executable, "-c", CORE_PROBE], env=env, capture_output=True,
                           text=True, check=True)
    return json.loads(child.stdout.strip().splitlines()[-1])


def test_the_child_really_runs_other_code_paths():
    """The forcing takes: in the child none of numpy's dispatched targets is active, and every
    OpenBLAS that numpy and scipy load runs another core's kernels than by default (OpenBLAS
    names it: Haswell by default on the AMD EPYC here, Katmai when forced to Prescott)."""
    if not os.path.exists("/proc/self/maps"):
        pytest.skip("no /proc/self/maps to find the loaded OpenBLAS libraries")
    default, forced = _probe(dict(os.environ)), _probe(forced_dispatch())
    assert forced["active"] == 0
    if "OPENBLAS_CORETYPE" in os.environ or not default["cores"]:
        pytest.skip(f"OpenBLAS not found, or its core set outside the test: {default}")
    assert set(forced["cores"]) == set(default["cores"])
    for path, core in default["cores"].items():
        assert forced["cores"][path] != core, (path, core)


def test_regeneration_and_certificates_hold_on_other_code_paths():
    """Every shipped design, rebuilt with its committed record under forced dispatch, gives every
    committed file byte for byte, keeps every recorded array and the certificate's key."""
    child = subprocess.run([sys.executable, "-c", CHILD, str(ROOT), *DESIGNS],
                           env=forced_dispatch(), capture_output=True, text=True, timeout=1800)
    assert child.returncode == 0, child.stderr[-3000:]
    result = json.loads(child.stdout.strip().splitlines()[-1])
    assert result["active"] == []
    for name, outcome in result["designs"].items():
        assert outcome == {"stale": [], "changed": [], "key_holds": True}, (name, outcome)


@pytest.fixture
def shipped_copy(tmp_path):
    """A copy of the committed cart-pendulum folder, outside the repository."""
    folder = tmp_path / "cart_pendulum"
    shutil.copytree(ROOT / "generated" / "cart_pendulum", folder)
    return folder


def test_the_design_script_on_other_code_paths_leaves_the_folder_as_committed(shipped_copy):
    """What `git status` sees after a user runs the design script on another machine: the
    cart-pendulum's script, run under forced dispatch into a copy of the committed folder,
    rewrites it with the same bytes, report and plots included (its certificate reused)."""
    before = {p.relative_to(shipped_copy).as_posix(): p.read_bytes()
              for p in sorted(shipped_copy.rglob("*")) if p.is_file()}
    run = subprocess.run([sys.executable, str(ROOT / "designs" / "cart_pendulum.py"), "--out",
                          str(shipped_copy)], env=forced_dispatch(), capture_output=True,
                         text=True, timeout=1800, cwd=shipped_copy.parent)
    assert run.returncode == 0, run.stderr[-3000:]
    kept = re.search(r"numbers: (\d+) of (\d+) recorded arrays kept", run.stdout)
    recorded = len(json.loads(before["numbers.json"])["numbers"])  # 35 for the cart
    assert kept and int(kept.group(1)) == int(kept.group(2)) == recorded, run.stdout[:2000]
    assert "certificate: PASSED" in run.stdout
    after = {p.relative_to(shipped_copy).as_posix(): p.read_bytes()
             for p in sorted(shipped_copy.rglob("*")) if p.is_file()}
    assert sorted(after) == sorted(before)
    assert [name for name in before if before[name] != after[name]] == []
