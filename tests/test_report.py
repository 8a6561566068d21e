"""report.md of every design: parameters, derived matrices with named common
subexpressions, the verification of every stage, the plots; kept current with the manifest."""

from __future__ import annotations

import hashlib
import re
import shutil

import numpy as np
import pytest

from conftest import DESIGNS, ROOT, design_path
from pjnn_sym.workflow import load_design, run_design
from pjnn_sym.report import STUDY_MARKER, format_symbolic, verification_rows


def _report(name: str) -> str:
    return (ROOT / "generated" / name / "report.md").read_text()


@pytest.mark.parametrize("name", DESIGNS)
def test_every_design_has_a_current_report(name):
    """The committed report names the SHA-256 of its manifest and every figure it shows exists."""
    folder = ROOT / "generated" / name
    sha = hashlib.sha256((folder / "manifest.json").read_bytes()).hexdigest()
    text = _report(name)
    assert f"`{sha}`" in text, f"{name}/report.md is stale: run python designs/{name}.py"
    figures = re.findall(r"\(plots/([\w.]+\.png)\)", text)
    for figure in figures:
        assert (folder / "plots" / figure).is_file(), figure
    assert len(set(figures)) == len(figures)


@pytest.mark.parametrize("name", DESIGNS)
def test_report_lists_the_robot_and_every_derived_matrix(builds, name):
    b = builds[name]
    text = _report(name)
    for link in b.design.robot.links:
        row = next(line for line in text.splitlines() if line.startswith(f"| {link.name} |"))
        assert f"| {link.mass:.4g} |" in row
        assert ("passive" in row) == (not link.actuated)
    for label in ("M  [mass matrix", "C  [Coriolis", "g  [gravity", "M_ab  [", "S_b  [", "𝓢  [",
                  "A_a  [", "B  [", "K  [(26)]", "G  [(26)]"):
        assert label in text, label


def test_common_subexpressions_are_named_and_mean_the_same(builds):
    """The printed form with ``@k`` names, put back together, evaluates to the matrix CasADi
    derived (pendubot's M, at a seeded configuration)."""
    import casadi as ca

    M = builds["pendubot"].dynamics.M
    text = format_symbolic("M", "", M)
    definitions = dict(re.findall(r"(@\d+) = (.+)", text))
    assert definitions, text
    body = text.split("(2x2)")[1].split("where")[0]
    for name in sorted(definitions, key=lambda k: -int(k[1:])):
        body = re.sub(re.escape(name) + r"(?!\d)", "(" + definitions[name] + ")", body)
        definitions = {k: re.sub(re.escape(name) + r"(?!\d)", "(" + definitions[name] + ")", v)
                       for k, v in definitions.items()}
    symbols = ca.symvar(M)
    values = np.random.default_rng(3).uniform(-2.0, 2.0, len(symbols))
    namespace = {"cos": np.cos, "sin": np.sin, "__builtins__": {}}
    namespace.update({str(s): v for s, v in zip(symbols, values)})
    printed = np.array(eval(body.replace("\n", ""), namespace), dtype=float)  # noqa: S307
    derived = np.array(ca.Function("M", symbols, [M])(*values))
    assert np.allclose(printed, derived, rtol=1e-5, atol=1e-12)  # printed to 6 digits


@pytest.mark.parametrize("name", DESIGNS)
def test_report_has_every_verification_row_within_its_bound(builds, name):
    b = builds[name]
    text = _report(name)
    rows = verification_rows(b)
    stages = {stage for stage, *_ in rows}
    assert {"model", "partition", "gains"} <= stages
    if b.reference is not None:
        assert {"plan", "LQR"} <= stages
    if b.control is not None:
        assert "controller" in stages
    for stage, check, value, bound in rows:
        assert f"| {stage} | {check.replace('|', chr(92) + '|')} |" in text, check
        match = re.match(r"<= ([0-9.e+-]+)", bound)
        if match:
            assert value <= float(match.group(1)), (stage, check, value, bound)
        elif bound.startswith(">= "):
            assert value >= float(bound[3:].split()[0]), (stage, check, value, bound)


def test_lqr_second_method_catches_a_wrong_table(builds):
    """The Riccati cross-check (scipy DOP853 on the plain ODE) fails on a perturbed table."""
    from dataclasses import replace

    from pjnn_sym.report import _riccati_second_method

    lqr = builds["cart_pendulum"].lqr
    assert _riccati_second_method(lqr) <= 1e-8
    P = lqr.P.copy()
    P[0] *= 1.0 + 1e-6
    assert _riccati_second_method(replace(lqr, P=P)) > 1e-7


@pytest.mark.parametrize("name", [n for n in DESIGNS if n in ("cart_pendulum", "rail_arm",
                                                             "gantry_pendulum")])
def test_report_shows_the_closed_loop(name):
    text = _report(name)
    section = text.split("## Closed loop")[1].split("\n## ")[0]
    honn = next(line for line in section.splitlines() if line.startswith("| HONN"))
    cells = [c.strip() for c in honn.split("|")]
    assert cells[2] == "2" and cells[3] == "0", honn  # two paths, none fell
    assert float(cells[4].split()[0]) < 1e-2, honn  # pole RMS over the window, rad
    assert "(plots/closed_loop_pole.png)" in section


def test_urdf_design_report_names_its_source():
    text = _report("rail_arm")
    assert "Imported from `rail_arm.urdf`" in text
    assert "`elbow` ← joint `elbow` moving `forearm` + `flange`" in text


@pytest.mark.slow
def test_regenerating_keeps_the_study_only_for_the_same_design(tmp_path):
    """run_design keeps a tracking-study section while the manifest is unchanged and drops it
    with a changed design (no closed loop here, to keep the test fast)."""
    source = ROOT / "generated" / "cart_pendulum"
    out = tmp_path / "cart_pendulum"
    shutil.copytree(source, out, ignore=shutil.ignore_patterns(
        "*.o", "*.a", "*.so", "*.elf", "*_demo", "*_demo.csv", "demo_host"))  # make's products
    study = _report("cart_pendulum")[_report("cart_pendulum").index(STUDY_MARKER):]
    design = load_design(design_path("cart_pendulum"))
    run_design(design, out, quiet=True, closed_loop=False)
    text = (out / "report.md").read_text()
    assert text.endswith(study) and "## Closed loop" not in text
    changed = load_design(design_path("cart_pendulum"))
    from dataclasses import replace
    changed = replace(changed, description="changed")
    run_design(changed, out, quiet=True, closed_loop=False)
    assert STUDY_MARKER not in (out / "report.md").read_text()
