"""The README's Python example, run as a user would: its code blocks, in order, in a fresh
folder. It designs, certifies and writes a cart-pendulum, builds the folder and calls the
compiled controller. It also checks what it imports comes from the package's public API."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT


@pytest.mark.slow  # about 50 s: the example's design is certified from scratch
def test_readme_python_example_runs_and_its_controller_answers(tmp_path):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 2, "the README's example is two python blocks"
    imports = re.findall(r"^from (pjnn_sym[\w.]*) import", blocks[0], flags=re.M)
    assert imports == ["pjnn_sym"], f"the example imports from {imports}, not the public API"
    script = tmp_path / "readme_example.py"
    script.write_text("\n".join(blocks) + "\nimport numpy as np\n"
                      "np.save('answer.npy', np.concatenate([np.ravel(xc), np.ravel(tau)]))\n")
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    folder = tmp_path / "build" / "my_cart"
    assert {"my_cart.c", "my_cart_api.h", "manifest.json", "report.md"} <= \
        {p.name for p in folder.iterdir()}
    answer = np.load(tmp_path / "answer.npy")
    tau = answer[-1]
    assert np.all(np.isfinite(answer)) and abs(tau) <= 20.0  # limits.effort of the example
    # started at the measurement (controller_start), a rig at rest with the pole 0.02 rad off
    # gets what the pole asks (measured 4.6 N, toward the lean), not the -16 N of the plan's
    # -1.01 m/s velocity error that starting from init() gave
    assert 0.0 < tau < 8.0, tau
    assert '"passed": true' in (folder / "manifest.json").read_text()
