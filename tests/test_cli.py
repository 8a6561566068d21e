"""The command line and the design scripts, as a user runs them."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import ROOT, design_path, with_certificate
from pjnn_sym import ValidationError
from pjnn_sym.cli import main, parse_state


def _run(*args, cwd=ROOT):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd)


def test_design_script_prints_model_and_writes_folder(tmp_path):
    out = with_certificate("cart_pendulum", tmp_path / "cp")
    result = _run(str(design_path("cart_pendulum")), "--out", str(out), "--at", "q=0,0.2,dq=0,1")
    assert result.returncode == 0, result.stderr
    text = result.stdout
    for label in ("M  [mass matrix, (5)]", "C  [Coriolis", "g  [gravity", "S_b", "𝓜", "𝓢",
                  "𝓒_a", "𝓒_b", "𝓖", "A_a", "A_b", "B  [(12)]", "-- verification", "cos(q_pole)"):
        assert label in text, label
    # numeric M at θ = 0.2: M12 = m l cos θ = 0.23 * 0.18 * cos 0.2
    assert "0.040575" in text
    assert sorted(p.name for p in out.iterdir()) == [
        "CMakeLists.txt", "Makefile", "cart_pendulum.c", "cart_pendulum.h", "cart_pendulum_api.c",
        "cart_pendulum_api.h", "cart_pendulum_demo.c", "manifest.json", "mcu", "plan.csv",
        "plots", "report.md", "SHA256SUMS"]
    assert sorted(p.name for p in (out / "plots").iterdir()) == sorted(
        ["lqr_gains.png", "plan.png"] + [f"closed_loop_{k}.png" for k in (
            "pole", "actuated", "force", "matching_error", "weights", "learning", "tracking_band",
            "settling")])
    report = (out / "report.md").read_text()
    assert "## Closed loop" in report and "wrote " in text and "report.md" in text


def test_inspect_command(capsys, tmp_path):
    script = tmp_path / "bare_pendubot.py"  # the pendubot's robot alone: no reference design
    script.write_text(f"import sys\nsys.path.insert(0, {str(design_path('pendubot').parent)!r})\n"
                      "import pendubot\nfrom pjnn_sym import make_design\n"
                      "def design():\n"
                      "    return make_design('pendubot', pendubot.pendubot_robot())\n")
    plots = tmp_path / "plots"
    plots.mkdir()
    assert main(["inspect", str(script), "--at", "q=0.1,0.2", "--plots", str(plots)]) == 0
    text = capsys.readouterr().out
    assert "design 'pendubot'" in text and "-- numeric at q = [0.1 0.2]" in text
    assert "K  [(26)]" in text and "T  [(27)]" in text
    assert list(plots.iterdir()) == []  # no LQR in this design: no plots


def test_inspect_writes_lqr_and_plan_plots(capsys, tmp_path):
    assert main(["inspect", str(design_path("cart_pendulum")), "--at", "q=0,0.1,dq=0,0",
                 "--plots", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "ideal gains with the LQR reference model at t = 0 s" in text
    assert "plan: RMS(q_b - q_bd) after 5 s" in text
    for name in ("lqr_gains.png", "plan.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lqr_gains.png", "plan.png"]


def test_errors_are_one_line_messages_not_tracebacks(tmp_path):
    script = tmp_path / "bad.py"
    script.write_text(
        "from pjnn_sym import Link, Robot, make_design\n"
        "def design():\n"
        "    cart = Link('cart', 'prismatic', axis=(1, 0, 0), mass=-2.0)\n"
        "    return make_design('bad', Robot('bad', (cart,)))\n")
    result = subprocess.run([sys.executable, "-m", "pjnn_sym.cli", "generate", str(script),
                             "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "link (cart).mass: -2.0 kg is not positive; expected a value > 0 kg" in result.stderr
    assert not (tmp_path / "out").exists()
    missing = _run("-m", "pjnn_sym.cli", "inspect", str(tmp_path / "nope.py"))
    assert missing.returncode == 2 and "DESIGN: " in missing.stderr and "is not a file" in missing.stderr


@pytest.mark.parametrize("text, message", [
    ("q=1", r"--at q: '1' has 1 value\(s\); expected 2"),
    ("x=1,2", r"--at: 'x=1,2' is not of the form"),
    ("dq=1,2", r"gives no q"),
    ("q=a,b", r"not a list of numbers"),
])
def test_parse_state_rejects(text, message):
    with pytest.raises(ValidationError, match=message):
        parse_state(text, 2)
