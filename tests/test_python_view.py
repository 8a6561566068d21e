"""The Python view of a generated folder (docs/generated-folder.md, "Calling the generated functions from
Python"): the compiled library loaded with casadi.external is the build's CasADi Functions."""

from __future__ import annotations

import json
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from conftest import ROOT, relative_error

NAME = "cart_pendulum"
BUILD_PRODUCTS = ("*.o", "*.a", "*.so", "*.elf", "*_demo", "*_demo.csv", "demo_host")


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """``lib<name>.so`` built by the folder's own Makefile in a copy of the committed folder."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    folder = tmp_path_factory.mktemp("python_view") / NAME
    shutil.copytree(ROOT / "generated" / NAME, folder,
                    ignore=shutil.ignore_patterns(*BUILD_PRODUCTS))
    subprocess.run(["make", "-s", "-C", str(folder), f"lib{NAME}.so"], check=True,
                   capture_output=True, text=True)
    return folder / f"lib{NAME}.so"


def test_generated_controller_called_from_python_is_the_build(library, builds):
    """``init()`` gives ``{'xc': DM}`` of the manifest's length; 200 closed-loop periods of the
    compiled ``controller_step`` (on the compiled noise-free ``plant_step``) equal the build's
    Function to 1e-12."""
    manifest = json.loads((library.parent / "manifest.json").read_text())
    layout = manifest["controller"]["xc_layout"]
    nxc = sum(block["length"] for block in layout)
    assert nxc == manifest["controller"]["nxc"]
    init = ca.external(f"{NAME}_controller_init", str(library))
    step = ca.external(f"{NAME}_controller_step", str(library))
    plant = ca.external(f"{NAME}_plant_step", str(library))
    assert [step.name_in(i) for i in range(step.n_in())] == ["xc", "x", "t"]
    assert [step.name_out(i) for i in range(step.n_out())] == ["xc_next", "tau_a"]

    result = init()
    assert set(result) == {"xc"} and isinstance(result["xc"], ca.DM)
    xc = result["xc"]
    assert xc.shape == (nxc, 1)
    controller = builds[NAME].controller
    assert relative_error(xc, controller.init()["xc"]) <= 1e-12

    x, t, dt = np.array([0.0, 0.05, -1.01, 0.0]), 0.0, manifest["controller"]["dt"]
    for _ in range(200):
        xc_next, tau_a = step(xc, x, t)
        expected_xc, expected_tau = controller.step(xc, x, t)
        assert relative_error(xc_next, expected_xc) <= 1e-12
        assert relative_error(tau_a, expected_tau) <= 1e-12
        x = np.array(plant(x, tau_a, np.zeros(2))).ravel()
        xc, t = xc_next, t + dt
    assert np.all(np.isfinite(x)) and abs(x[1]) < 0.5  # the pole is still up
