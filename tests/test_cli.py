"""The command line and the design scripts, as a user runs them."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import ROOT, design_path, with_certificate
import pjnn_sym
from pjnn_sym import ValidationError
from pjnn_sym.cli import design_main, main
from pjnn_sym.workflow import load_design, parse_state

COMMANDS = ("generate", "inspect", "simulate", "campaign", "plot-demo", "urdf")


def _run(*args, cwd=ROOT):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd)


def test_design_script_prints_model_and_writes_folder(tmp_path):
    """The script prints the model and writes the folder; a second run with --quiet into
    another folder writes the same report.md byte for byte: it records the canonical command
    (`python designs/<name>.py`), not --out, --quiet or --at."""
    out = with_certificate("cart_pendulum", tmp_path / "cp")
    quiet = with_certificate("cart_pendulum", tmp_path / "quiet")
    # the two runs are independent: side by side, one per core
    first = subprocess.Popen([sys.executable, str(design_path("cart_pendulum")), "--out", str(out),
                              "--at", "q=0,0.2,dq=0,1"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=ROOT)
    again = _run("designs/cart_pendulum.py", "--quiet", "--out", str(quiet))
    stdout, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    assert again.returncode == 0 and again.stdout == "", again.stderr
    result = subprocess.CompletedProcess(first.args, first.returncode, stdout, stderr)
    report = (out / "report.md").read_bytes()
    assert (quiet / "report.md").read_bytes() == report
    assert "Written by `python designs/cart_pendulum.py` for the design" in report.decode()
    text = result.stdout
    for label in ("M  [mass matrix, (5)]", "C  [Coriolis", "g  [gravity", "S_b", "𝓜", "𝓢",
                  "𝓒_a", "𝓒_b", "𝓖", "A_a", "A_b", "B  [(12)]", "-- verification", "cos(q_pole)"):
        assert label in text, label
    # numeric M at θ = 0.2: M12 = m l cos θ = 0.23 * 0.18 * cos 0.2
    assert "0.040575" in text
    assert sorted(p.name for p in out.iterdir()) == sorted([
        "CMakeLists.txt", "Makefile", "cart_pendulum.c", "cart_pendulum.h", "cart_pendulum_api.c",
        "cart_pendulum_api.h", "cart_pendulum_demo.c", "manifest.json", "mcu", "numbers.json",
        "plan.csv",
        "plots", "report.md", "SHA256SUMS"])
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


def test_inspect_without_plots_writes_nothing(tmp_path):
    """``inspect`` only prints: no PNG (nor anything else) appears in the current folder
    (``--no-plots`` says the default; it is refused together with ``--plots``)."""
    result = _run("-m", "pjnn_sym.cli", "inspect", str(design_path("cart_pendulum")), "--at",
                  "q=0,0.1", "--no-plots", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "-- verification" in result.stdout and "wrote" not in result.stdout
    assert list(tmp_path.iterdir()) == []
    both = _run("-m", "pjnn_sym.cli", "inspect", str(design_path("cart_pendulum")), "--plots",
                str(tmp_path / "p"), "--no-plots", cwd=tmp_path)
    assert both.returncode == 2 and "not allowed with argument" in both.stderr
    assert len(both.stderr.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def _sibling_design(folder, name: str):
    """A design script importing ``helper`` (beside it) at its top and ``late`` (beside it)
    inside design(); both modules name the folder's design."""
    folder.mkdir()
    (folder / "helper.py").write_text(
        f"NAME = {name!r}\n"
        "def robot():\n"
        "    from pjnn_sym import Link, Robot, rod_inertia\n"
        "    cart = Link('cart', 'prismatic', axis=(1, 0, 0), mass=2.4)\n"
        "    pole = Link('pole', 'revolute', axis=(0, 1, 0), mass=0.23, com=(0, 0, 0.18),\n"
        "                inertia=rod_inertia(0.23, 0.36, along='z'), actuated=False)\n"
        "    return Robot(NAME, (cart, pole), gravity=(0, 0, -9.81))\n")
    (folder / "late.py").write_text(f"DESCRIPTION = 'the {name} design'\n")
    script = folder / f"{name}_design.py"
    script.write_text("import helper\n"
                      "from pjnn_sym import make_design\n"
                      "def design():\n"
                      "    import late\n"
                      "    from helper import robot\n"
                      "    return make_design(helper.NAME, robot(),\n"
                      "                       description=late.DESCRIPTION)\n")
    return script


def test_design_imports_the_modules_beside_it(tmp_path):
    """A module beside the script is importable at the script's top and inside design(); a
    module of the same name beside another design is not taken from the cache instead."""
    alpha = _sibling_design(tmp_path / "a", "alpha")
    beta = _sibling_design(tmp_path / "b", "beta")
    path = list(sys.path)
    for script, name in ((alpha, "alpha"), (beta, "beta"), (alpha, "alpha")):
        design = load_design(script)
        assert (design.name, design.description) == (name, f"the {name} design")
    assert sys.path == path
    result = _run("-m", "pjnn_sym.cli", "inspect", str(beta), cwd=tmp_path)
    assert result.returncode == 0 and "design 'beta'" in result.stdout, result.stderr


def test_help_is_plain_text(capsys):
    """No reStructuredText quoting in any --help, and every subcommand has a description."""
    texts = []
    for words in [[]] + [[command] for command in COMMANDS]:
        with pytest.raises(SystemExit) as stop:
            main([*words, "--help"])
        assert stop.value.code == 0
        texts.append(capsys.readouterr().out)
    with pytest.raises(SystemExit) as stop:
        design_main(lambda: None, ["--help"])
    assert stop.value.code == 0
    texts.append(capsys.readouterr().out)
    for text in texts:
        assert "``" not in text and ":func:" not in text and ":class:" not in text, text
    assert "writes nothing, unless --plots" in texts[2].lower().replace("\n", " ")
    for command, text in zip(COMMANDS, texts[1:]):
        assert text.split("\n\n")[1].strip(), command  # the description under the usage


def test_version():
    result = _run("-m", "pjnn_sym.cli", "--version")
    assert result.returncode == 0 and result.stderr == ""
    assert result.stdout == f"pjnn-sym {pjnn_sym.__version__}\n"


def test_package_exports_the_public_api():
    """Every name of ``__all__`` is there; the workflow and the command line load on first use
    (``import pjnn_sym`` alone does not load matplotlib)."""
    from pjnn_sym import codegen, pipeline, study, workflow

    for name in pjnn_sym.__all__:
        assert getattr(pjnn_sym, name) is not None, name
    assert pjnn_sym.build is pipeline.build and pjnn_sym.generate is codegen.generate
    assert pjnn_sym.write is codegen.write and pjnn_sym.run_study is study.run_study
    assert pjnn_sym.Scenario is study.Scenario and pjnn_sym.design_main is design_main
    for name in ("load_design", "run_design", "run_simulation", "run_urdf", "run_campaign_design"):
        assert getattr(pjnn_sym, name) is getattr(workflow, name), name
    fresh = _run("-c", "import sys, pjnn_sym; print('matplotlib' in sys.modules, "
                 "'pjnn_sym.cli' in sys.modules)")
    assert fresh.stdout.split() == ["False", "False"], fresh.stderr
