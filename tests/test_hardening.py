"""Bad input, from the Python API to the command line and the filesystem: every case is refused
with a named error (a one-line message and exit code 2 on the command line), in bounded time,
and leaves nothing written.

Each case is classified as ``clear`` (the named refusal), ``traceback`` (another exception, or
a CLI message that is not one line), ``hang`` (still running after ``HANG_GUARD``: a guard, not a
speed requirement; benchmarks measure speed), ``silent`` (accepted)
or ``written`` (refused, but files appeared); every test asserts ``clear``. ``python
tests/test_hardening.py`` prints the totals per family.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import signal
import sys
import threading
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # as pytest does: run as a script too
from conftest import ROOT, design_path  # noqa: E402
from pjnn_sym import Link, Robot, make_design, rod_inertia  # noqa: E402
from pjnn_sym.cli import main  # noqa: E402
from pjnn_sym.errors import ModelError, ValidationError  # noqa: E402
from pjnn_sym.fileio import prepare_plain_folder, prepare_target  # noqa: E402
from pjnn_sym.pipeline import build  # noqa: E402
from pjnn_sym.urdf import chain_from_urdf_string  # noqa: E402

# s: a case still running after this is a hang (interrupted by SIGALRM). An order of magnitude
# above the slowest refusal measured (the refusals that need the model and the plan: 100-120 s
# on a 2-core machine at load 6-8); no pass/fail depends on how fast a refusal is.
HANG_GUARD = 1200


class _Hang(BaseException):  # not an Exception: the CLI's guard must not report it as a failure
    """Raised in a case that outlives :data:`HANG_GUARD`."""


@contextlib.contextmanager
def _hang_guard(seconds: int):
    """Interrupt the block with :class:`_Hang` after ``seconds`` (SIGALRM, main thread)."""
    def interrupt(signum, frame):
        raise _Hang()

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)

BAD_NAMES = ("", "cart\n", "\ncart", "cart ", " cart", "_cart", "cart_", "ca__rt", "1cart",
             "ca-rt", "ca.rt", "ca/rt", "../cart", "x" * 33, "int", "while", "class", "lambda",
             "None", "string", "math", "Math", "stdio", "time", "con", "NUL", "é", "cart\x00",
             123, None, b"cart")


def _pole(**change) -> Link:
    fields = dict(name="pole", joint="revolute", axis=(0, 1, 0), mass=0.23, com=(0, 0, 0.18),
                  inertia=rod_inertia(0.23, 0.36, along="z"), actuated=False)
    fields.update(change)
    return Link(**fields)


def _cart(**change) -> Link:
    fields = dict(name="cart", joint="prismatic", axis=(1, 0, 0), mass=2.4)
    fields.update(change)
    return Link(**fields)


def _robot(**change) -> Robot:
    fields = dict(name="cp", links=(_cart(), _pole()), gravity=(0, 0, -9.81))
    fields.update(change)
    return Robot(**fields)


LQR = dict(Q=[[1000.0]], M_d=[[1.0]], t0=0.0, tf=22.0, step=0.005)
PLAN = dict(q_bd="pi/30*sin(t)", k1=64.0, k2=16.0, q0=[0.0, 0.0], dq0=[None, 0.0])
CONTROLLER = dict(dt=0.001, noise=[0.01, 0.001])


def _design(name="cp", robot=None, lqr=None, plan=None, controller=None, **options):
    return make_design(name, robot or _robot(), lqr=dict(LQR, **(lqr or {})),
                       plan=dict(PLAN, **(plan or {})),
                       controller=dict(CONTROLLER, **(controller or {})), **options)


@dataclass(frozen=True)
class Case:
    """One bad input: ``run`` must raise a named error (or, on the CLI, return 2) whose message
    holds ``field``."""

    family: str
    label: str
    run: Callable[[Path], object]
    field: str
    cli: bool = False
    builds: bool = False  # refused only once the model and the plan are built


def _api_cases() -> list[Case]:
    cases = []
    for bad in BAD_NAMES:
        cases += [Case("names", f"design {bad!r}", lambda _, b=bad: make_design(b, _robot()),
                       "design.name"),
                  Case("names", f"link {bad!r}", lambda _, b=bad: _cart(name=b), ".name"),
                  Case("names", f"robot {bad!r}", lambda _, b=bad: _robot(name=b), "robot.name")]
    numbers = {"mass": (-1.0, 0.0, math.nan, math.inf, "1", True, None),
               "com": ((math.nan, 0, 0), (0, 0), "abc", (0, 0, math.inf)),
               "axis": ((0, 0, 0), (math.nan, 1, 0), (1, 0), "x"),
               "origin_xyz": ((math.nan, 0, 0), (0, 0, 0, 0)),
               "origin_rpy": ((math.inf, 0, 0), "rpy"),
               "inertia": (np.diag([-1.0, 1, 1]), [[1, 2, 0], [0, 1, 0], [0, 0, 1]],
                           np.diag([1.0, 1, 3]), np.eye(2), np.full((3, 3), math.nan)),
               "joint": ("spherical", 1, "Revolute"), "actuated": (1, "no")}
    for key, values in numbers.items():
        for value in values:
            cases.append(Case("link fields", f"{key}={value!r}",
                              lambda _, k=key, v=value: _pole(**{k: v}), key))
    cases += [
        Case("robot", "one link", lambda _: _robot(links=(_cart(),)), "robot.links"),
        Case("robot", "13 joints", lambda _: _robot(links=tuple(
            _cart(name=f"c{i}") for i in range(12)) + (_pole(),)), "robot.links"),
        Case("robot", "links not Links", lambda _: _robot(links=("cart", "pole")), "links"),
        Case("robot", "links a string", lambda _: _robot(links="cartpole"), "robot.links"),
        Case("robot", "gravity NaN", lambda _: _robot(gravity=(0, 0, math.nan)), "gravity"),
        Case("robot", "passive first", lambda _: _robot(links=(_pole(), _cart())), "actuated"),
        Case("robot", "two passive", lambda _: _robot(links=(_cart(actuated=False), _pole())),
             "actuated"),
        Case("robot", "duplicate names", lambda _: _robot(links=(_cart(), _pole(name="cart"))),
             "name"),
        Case("robot", "no coupling", lambda _: build(_design(robot=_robot(links=(
            _cart(), _pole(com=(0, 0, 0), inertia=np.diag([1e-3, 1e-3, 1e-3])))))),
             "coupling", builds=True),
    ]
    lqr = {"Q": ([[-1.0]], [[0.0]], "abc", [["a"]], [[1.0, 0.0]], [[math.nan]]),
           "M_d": ("abc", [[1.0, "x"]], [[-1.0]], [[1.0, 0.0], [0.0, 1.0]], None, {"a": 1},
                   [[math.inf]]),
           "t0": (math.nan, "0", None), "tf": (0.0, -1.0, math.inf),
           "step": (0.0, -0.005, 0.007, 1e-9, 4e-4, math.nan, "0.005", 22.0),
           "Qf": ([[-1.0, 0], [0, 0]], "x", np.eye(3))}
    for key, values in lqr.items():
        for value in values:
            cases.append(Case("lqr", f"{key}={value!r}",
                              lambda _, k=key, v=value: _design(lqr={k: v}), f"lqr.{key}"))
    cases += [Case("lqr", "unknown option", lambda _: _design(lqr={"R": 1}), "lqr"),
              Case("lqr", "missing Q", lambda _: make_design("cp", _robot(), lqr={
                  k: v for k, v in LQR.items() if k != "Q"}, plan=PLAN), "lqr.Q")]
    targets = (None, 3.0, "", "sin(", "t +* 2", "foo(t)", "__import__('os').system('true')",
               "t.real", "[t]", "lambda: t", "sin(t, t)", "sin(t=1)", "t if t else 1",
               "sin(t)+" * 2000 + "t", "sin(" * 200 + "t" + ")" * 200, "-" * 1000 + "t",
               "1" * 400, "1e400", "10**400", "log(t)", "1/(t-1)", "sqrt(t-100)", "t**-1",
               "exp(1000*t)", "tan(pi/2 + 0*t)" * 0 + "1/sin(pi*t)", "cart\x00", "pi/0")
    for text in targets:
        cases.append(Case("plan target", repr(text)[:40],
                          lambda _, v=text: _design(plan={"q_bd": v}), "plan.q_bd"))
    plan = {"k1": (-1.0, 0.0, math.nan, "64"), "k2": (-16.0, math.inf),
            "q0": ([0.0], [0.0, math.nan], "00"), "dq0": ([0.0, None], [0.0], "x"),
            "posture": ({"home": [0.0]}, "home")}
    for key, values in plan.items():
        for value in values:
            cases.append(Case("plan", f"{key}={value!r}",
                              lambda _, k=key, v=value: _design(plan={k: v}), f"plan.{key}"))
    cases.append(Case("controller", "dt too coarse for the dynamics", lambda _: build(_design(
        controller={"dt": 0.5})), "controller.dt", builds=True))
    controller = {"dt": (0.0, -0.001, math.nan, "0.001", True), "noise": ([-0.01, 0.0], [0.01],
                                                                          "x", [math.nan, 0]),
                  "order": (-1, 7, 1.5, "2", True), "order_v": (99,),
                  "samples": (10 ** 9, 50, 4000.0), "init": ("random",),
                  "robust": ("tanh",), "gamma": ({"K": -1.0}, {"Z": 1.0}, "big"),
                  "sigma": (-1.0,), "k2": (math.nan,), "boundary": (0.0,),
                  "regressors": ("all",), "law": ("mine",), "outer_loop": ({"omega": -1.0},
                                                                             {"x": 1}),
                  "accel_limit": ([-1.0], "max"), "Q_m": (np.eye(3),), "inputs": (["q_pole",
                                                                                   "q_pole"],)}
    for key, values in controller.items():
        for value in values:
            cases.append(Case("controller", f"{key}={value!r}",
                              lambda _, k=key, v=value: _design(controller={k: v}),
                              f"controller.{key}"))
    cases.append(Case("controller", "unknown option",
                      lambda _: _design(controller={"gain": 1.0}), "controller"))
    limits = {"effort": ([-1.0], [0.0], [1.0, 2.0], "20", [math.nan]),
              "position": ([(1.5, -1.5), None], [(0, 0), None], [(-1, 1)], "rail",
                           [(-1, math.inf), None]),
              "velocity": ([-1.0, None], [0.0, None], [math.nan, None], [1.0], "fast"),
              "torque": ([1.0],)}
    for key, values in limits.items():
        for value in values:
            cases.append(Case("limits", f"{key}={value!r}",
                              lambda _, k=key, v=value: _design(limits={k: v}), "limits"))
    for value in ("a\x00b", b"out", "", 3, None):
        cases.append(Case("paths", f"prepare_target({value!r})",
                          lambda _, v=value: prepare_target(v), "--out"))
        cases.append(Case("paths", f"prepare_plain_folder({value!r})",
                          lambda _, v=value: prepare_plain_folder(v, "--plots"), "--plots"))
    cases += [
        Case("limits", "plan faster than limits.velocity", lambda _: build(_design(limits={
            "velocity": [0.5, None]})), "limits.velocity", builds=True),
        Case("limits", "plan leaves the rail", lambda _: build(_design(limits={"position": [
            (-0.5, 0.5), None]})), "limits.position", builds=True),
        Case("options", "sensing resolution 0", lambda _: _design(sensing={"resolution": [
            0.0, 1e-3]}), "sensing.resolution"),
        Case("options", "sensing unknown", lambda _: _design(sensing={"counts": 1}), "sensing"),
        Case("options", "sensing cutoff NaN", lambda _: _design(sensing={
            "resolution": [1e-4, 1e-3], "cutoff": math.nan}), "sensing.cutoff"),
        Case("options", "requirements fall 2", lambda _: _design(requirements={"fall": 2.0}),
             "requirements.fall"),
        Case("options", "requirements unknown", lambda _: _design(requirements={"x": 1}),
             "requirements"),
        Case("options", "envelope paths 1", lambda _: _design(envelope={"paths": 1}),
             "envelope.paths"),
        Case("options", "envelope start fallen", lambda _: _design(envelope={"start": 0.6}),
             "envelope.start"),
        Case("options", "codegen model", lambda _: _design(codegen={"model": "fast"}),
             "codegen.model"),
        Case("options", "controller without plan", lambda _: make_design(
            "cp", _robot(), controller=CONTROLLER), "controller"),
        Case("options", "description two lines", lambda _: _design(description="a\nb"),
             "description"),
    ]
    return cases


ROBOT_URDF = """<robot name="r">
  <link name="base"/>
  <link name="cart"><inertial><mass value="{mass}"/><inertia ixx="0" ixy="0" ixz="0" iyy="0"
    iyz="0" izz="0"/></inertial></link>
  <link name="pole"><inertial><origin xyz="0 0 0.18"/><mass value="0.23"/><inertia ixx="0.002"
    ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0"/></inertial></link>
  <joint name="x" type="prismatic"><parent link="base"/><child link="cart"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="20" velocity="2"/></joint>
  <joint name="theta" type="continuous"><parent link="cart"/><child link="pole"/>
    <axis xyz="0 1 0"/></joint>
</robot>"""


def _urdf(prolog: str = "", mass: str = "2.4", passive: str = "theta") -> Callable:
    return lambda _: chain_from_urdf_string(prolog + ROBOT_URDF.format(mass=mass), passive)


def _urdf_cases() -> list[Case]:
    dtd = [
        ('<!DOCTYPE robot SYSTEM "robot.dtd">', "&m;"),
        ('<!DOCTYPE robot [<!ENTITY m "2.9">]>', "&m;"),
        ('<!DOCTYPE robot [<!ENTITY m SYSTEM "file:///etc/hostname">]>', "&m;"),
        ('<!DOCTYPE robot [<!ENTITY a "1"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
         '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">]>', "&c;"),
        ('<!DOCTYPE robot PUBLIC "-//x//y" "http://example.com/r.dtd">', "2.4"),
        ("<!DOCTYPE robot>", "2.4"),
        ('<!DOCTYPE robot [<!ENTITY % p SYSTEM "http://example.com/x">%p;]>', "2.4"),
    ]
    cases = [Case("urdf", f"{prolog[:30]} {mass}", _urdf(prolog, mass), "URDF")
             for prolog, mass in dtd]
    cases += [
        Case("urdf", "undeclared entity", _urdf("", "&m;"), "URDF"),
        Case("urdf", "truncated", lambda _: chain_from_urdf_string(ROBOT_URDF.format(
            mass="2.4")[:300], "theta"), "URDF"),
        Case("urdf", "wrong root", lambda _: chain_from_urdf_string("<robots/>", "theta"),
             "URDF"),
        Case("urdf", "not XML", lambda _: chain_from_urdf_string("robot", "theta"), "URDF"),
        Case("urdf", "empty", lambda _: chain_from_urdf_string("", "theta"), "URDF"),
        Case("urdf", "binary", lambda _: chain_from_urdf_string(b"\x89PNG\r\n\x1a\n", "theta"),
             "URDF"),
        Case("urdf", "mass text", _urdf("", "heavy"), "mass"),
        Case("urdf", "mass negative", _urdf("", "-2.4"), "mass"),
        Case("urdf", "mass NaN", _urdf("", "nan"), "mass"),
        Case("urdf", "unknown passive", _urdf(passive="phi"), "passive"),
        Case("urdf", "passive not last", _urdf(passive="x"), "passive"),
        Case("urdf", "origin of four", lambda _: chain_from_urdf_string(ROBOT_URDF.format(
            mass="2.4").replace('xyz="0 0 0.18"', 'xyz="0 0 0.18 7"'), "theta"), "xyz"),
        Case("urdf", "mass 1_000", _urdf("", "1_000"), "value"),
        Case("urdf", "mass hex", _urdf("", "0x10"), "value"),
        Case("urdf", "lower without upper", lambda _: chain_from_urdf_string(
            ROBOT_URDF.format(mass="2.4").replace('upper="1" ', ''), "theta"), "lower"),
        Case("urdf", "velocity NaN", lambda _: chain_from_urdf_string(
            ROBOT_URDF.format(mass="2.4").replace('velocity="2"', 'velocity="nan"'), "theta"),
             "velocity"),
    ]
    return cases


def _cli(*argv: str) -> Callable[[Path], object]:
    """Run ``pjnn-sym ARGV`` in this process; ``{tmp}`` in an argument is the case's folder."""
    def run(tmp: Path):
        words = [a.replace("{tmp}", str(tmp)) for a in argv]
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(words)
            except SystemExit as exit_:
                code = exit_.code
        return code, err.getvalue()
    return run


CART = str(design_path("cart_pendulum"))
HEADER = "t,q_cart,q_pole,dq_cart,dq_pole,tau_cart\n"  # the cart demo's CSV header
HANGING = str(design_path("pendubot"))


def _setup(tmp: Path) -> None:
    """What the filesystem cases find in their folder."""
    (tmp / "file").write_text("not a folder\n")
    (tmp / "foreign").mkdir()
    (tmp / "foreign" / "notes.txt").write_text("mine\n")
    fake = tmp / "fake"
    fake.mkdir()
    (fake / "manifest.json").write_text('{"generator": {"name": "pjnn_sym"}}\n')
    (fake / "thesis.tex").write_text("\\documentclass{article}\n")
    (tmp / "dangling").symlink_to(tmp / "nowhere")
    locked = tmp / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    (tmp / "empty.csv").write_text("")
    (tmp / "header.csv").write_text(HEADER)
    (tmp / "old.csv").write_text("t,x0,x1,x2,x3,tau0\n0,0,0,0,0,0\n")  # an old demo's
    (tmp / "short.csv").write_text(HEADER + "0,1,2\n")
    (tmp / "text.csv").write_text(HEADER + "0,a,b,c,d,e\n")
    (tmp / "nan.csv").write_text(HEADER + "0,nan,0,0,0,0\n")
    (tmp / "foreign.csv").write_text("time,position\n0,1\n")
    (tmp / "backwards.csv").write_text(HEADER + "1,0,0,0,0,0\n0,0,0,0,0,0\n")
    (tmp / "binary.csv").write_bytes(b"\xff\xfe\x00\x01")
    (tmp / "bad.py").write_text("def design():\n    return 1 / 0\n")
    (tmp / "syntax.py").write_text("def design(:\n")
    (tmp / "wrong.py").write_text("def design():\n    return 42\n")
    (tmp / "none.py").write_text("x = 1\n")
    (tmp / "exits.py").write_text("import sys\nsys.exit(3)\n")
    (tmp / "deep.py").write_text("def design():\n    return design()\n")
    (tmp / "base.py").write_text("class Stop(BaseException):\n    pass\n\n\n"
                                 "def design():\n    raise Stop('mine')\n")
    (tmp / "badlimit.py").write_text(
        "import runpy\nbase = runpy.run_path(%r)\n"
        "from pjnn_sym import make_design\n"
        "def design():\n    return make_design('cp', base['cart_pendulum_robot'](), "
        "limits={'effort': [-1]})\n" % CART)
    (tmp / "nocontroller.py").write_text(
        "import runpy\nbase = runpy.run_path(%r)\n"
        "from pjnn_sym import make_design\n"
        "def design():\n    return make_design('cp', base['cart_pendulum_robot']())\n" % CART)
    (tmp / "robot.urdf").write_text('<!DOCTYPE robot [<!ENTITY m "2.9">]>'
                                    + ROBOT_URDF.format(mass="&m;"))
    (tmp / "good.urdf").write_text(ROBOT_URDF.format(mass="2.4"))


def _cli_cases() -> list[Case]:
    c = []
    add = (lambda family, label, field, *argv: c.append(
        Case(family, label, _cli(*argv), field, cli=True)))
    for design in ("{tmp}/missing.py", "{tmp}/file", "{tmp}/bad.py", "{tmp}/syntax.py",
                   "{tmp}/wrong.py", "{tmp}/none.py", "{tmp}/exits.py", "{tmp}/deep.py", "{tmp}/base.py",
                   "{tmp}/badlimit.py", "{tmp}"):
        add("cli design script", design, "DESIGN" if "badlimit" not in design else "effort",
            "generate", design, "--out", "{tmp}/out")
    for out, field in (("{tmp}/file", "--out"), ("{tmp}/file/sub", "--out"),
                       ("{tmp}/foreign", "notes.txt"), ("{tmp}/fake", "thesis.tex"),
                       ("{tmp}/dangling", "--out"), ("{tmp}/locked/out", "--out"),
                       (str(ROOT / "generated" / "cart_pendulum" / "sub"), "--out"),
                       (str(ROOT / "generated" / "cart_pendulum" / "plots"), "--out")):
        add("cli output folder", f"generate --out {out}", field, "generate", CART, "--out", out)
        add("cli output folder", f"simulate --out {out}", field, "simulate", CART, "--out", out)
    for out in ("{tmp}/file", "{tmp}/locked/plots", "{tmp}/file/plots",
                str(ROOT / "generated" / "cart_pendulum" / "plots")):
        add("cli output folder", f"inspect --plots {out}", "--plots", "inspect", CART,
            "--plots", out)
    for out in ("{tmp}/file", "{tmp}/foreign", "{tmp}/locked/c",
                str(ROOT / "generated" / "cart_pendulum")):
        add("cli output folder", f"campaign --out {out}", "--out", "campaign", CART, "--paths",
            "2", "--out", out)
    for out in ("{tmp}/file", "{tmp}/foreign", "{tmp}/dangling", "{tmp}/locked/u"):
        add("cli output folder", f"urdf --out {out}", "--out", "urdf", "{tmp}/good.urdf",
            "--passive", "theta", "--name", "cp", "--out", out)
    for csv in ("missing.csv", "empty.csv", "header.csv", "old.csv", "short.csv", "text.csv", "nan.csv",
                "foreign.csv", "backwards.csv", "binary.csv", "file"):
        add("cli plot-demo", csv, "csv", "plot-demo", CART, "{tmp}/" + csv, "--out",
            "{tmp}/p.png")
    add("cli plot-demo", "no controller", "controller", "plot-demo", "{tmp}/nocontroller.py",
        "{tmp}/header.csv", "--out", "{tmp}/p.png")
    add("cli plot-demo", "--out a folder", "--out", "plot-demo", CART, "{tmp}/header.csv",
        "--out", "{tmp}/foreign")
    add("cli plot-demo", "--out under a file", "--out", "plot-demo", CART, "{tmp}/header.csv",
        "--out", "{tmp}/file/p.png")
    add("cli plot-demo", "--out not png", "--out", "plot-demo", CART, "{tmp}/header.csv",
        "--out", "{tmp}/p.txt")
    for args, field in ((["--seeds", "0"], "seeds"), (["--seeds", "-3"], "seeds"),
                        (["--t-end", "-1"], "--t-end"), (["--t-end", "nan"], "--t-end"),
                        (["--t-end", "1e9"], "t_end"), (["--starts", "x"], "--starts"),
                        (["--starts", "0.9"], "start"), (["--starts", ""], "--starts"),
                        (["--noise", "a"], "--noise"), (["--noise", "0.1"], "noise"),
                        (["--noise", "-1,0"], "noise"), (["--mismatch", "cart.mass=abc"],
                                                        "mismatch"),
                        (["--mismatch", "wheel.mass=+1%"], "mismatch"),
                        (["--mismatch", "cart.mass=-150%"], "mismatch"),
                        (["--controllers", "pid"], "controllers"), (["--encoders"], "sensing"),
                        (["--seeds", "100000000"], "--seeds"),
                        (["--seeds", "100", "--starts", ",".join(["0"] * 65)], "--starts")):
        design = HANGING if args == ["--encoders"] else CART
        add("cli simulate", " ".join(args), field, "simulate", design, "--out", "{tmp}/out",
            *args)
    for args, field in ((["--paths", "0"], "paths"), (["--paths", "-1"], "paths"),
                        (["--paths", "2", "--noise-scale", "-1"], "noise"),
                        (["--paths", "2", "--noise-scale", "x"], "noise"),
                        (["--paths", "2", "--window", "5"], "--window"),
                        (["--paths", "2", "--window", "9,5"], "window"),
                        (["--paths", "2", "--mismatch", "pole.mass=+1"], "mismatch"),
                        (["--paths", "2", "--workers", "0"], "--workers"),
                        (["--paths", "2", "--chunk", "0"], "--chunk"),
                        (["--paths", "2", "--engine", "dask"], "--scheduler"),
                        (["--paths", "2", "--t-end", "9999"], "t_end")):
        add("cli campaign", " ".join(args), field, "campaign", CART, "--out", "{tmp}/camp", *args)
    for bad in BAD_NAMES[:30]:
        if isinstance(bad, str) and "\x00" not in bad and bad:
            add("cli urdf --name", repr(bad), "--name", "urdf", "{tmp}/good.urdf", "--passive",
                "theta", "--name", bad, "--out", "{tmp}/u")
    for args, field in ((["{tmp}/robot.urdf", "--passive", "theta"], "URDF"),
                        (["{tmp}/missing.urdf", "--passive", "theta"], "URDF"),
                        (["{tmp}/good.urdf", "--passive", "phi"], "passive"),
                        (["{tmp}/good.urdf", "--passive", "theta", "--gravity", "a,b,c"],
                         "--gravity"),
                        (["{tmp}/good.urdf", "--passive", "theta", "--gravity", "0,0"],
                         "--gravity"),
                        (["{tmp}/good.urdf", "--passive", "theta", "--gravity", "0,0,nan"],
                         "--gravity")):
        add("cli urdf", " ".join(args[1:]), field, "urdf", *args, "--name", "cp", "--out",
            "{tmp}/u")
    for argv, field in ((["frobnicate"], "invalid choice"), (["generate"], "required"),
                        (["generate", CART, "--bogus"], "unrecognized"),
                        (["simulate", CART, "--seeds", "many"], "invalid int"),
                        (["campaign", CART], "--paths"), (["inspect", CART, "--at", "q=1"],
                                                          "--at"),
                        (["inspect", CART, "--at", "q=a,b"], "--at"), ([], "required")):
        add("cli arguments", " ".join(argv[:1] + argv[2:]) or "(none)", field, *argv)
    return c


CASES = _api_cases() + _urdf_cases() + _cli_cases()


def _listing(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_size if p.is_file() else None)
            for p in sorted(folder.rglob("*")) if not p.is_symlink()}


def classify(case: Case, tmp: Path) -> tuple[str, str]:
    """Run ``case`` in the folder ``tmp``; its class and what it said."""
    _setup(tmp)
    shipped = ROOT / "generated" / "cart_pendulum"
    before, shipped_before = _listing(tmp), _listing(shipped)
    try:
        with _hang_guard(HANG_GUARD):
            result = case.run(tmp)
    except _Hang:
        return "hang", f"still running after {HANG_GUARD} s"
    except (ValidationError, ModelError) as error:
        outcome, message = "clear", str(error)
    except Exception as error:  # the defect this suite looks for
        return "traceback", f"{type(error).__name__}: {error}"
    else:
        if not case.cli:
            return "silent", f"accepted: {result!r}"[:200]
        code, message = result
        lines = message.strip().splitlines()
        if code == 0:
            return "silent", "exit 0"
        if code != 2 or len(lines) != 1 or "Traceback" in message:
            return "traceback", f"exit {code}: {message[-500:]}"
        outcome = "clear"
    (tmp / "locked").chmod(0o755)
    if _listing(tmp) != before or _listing(shipped) != shipped_before:
        return "written", message
    if case.field.lower() not in message.lower():
        return "traceback", f"does not name {case.field!r}: {message}"
    return outcome, message


@pytest.mark.parametrize("case", CASES, ids=[f"{c.family}: {c.label}" for c in CASES])
def test_bad_input_is_refused_by_name_leaving_nothing(case, tmp_path):
    if os.geteuid() == 0 and "locked" in case.label:
        pytest.skip("root writes into a read-only folder")
    outcome, message = classify(case, tmp_path)
    assert outcome == "clear", message


def test_the_suite_covers_the_review(tmp_path):
    """At least the review's 259 classes of bad input, in every family."""
    families = Counter(c.family for c in CASES)
    assert len(CASES) >= 259, len(CASES)
    assert min(families.values()) >= 4, families


if __name__ == "__main__":
    import tempfile

    totals: dict = {}
    for case in CASES:
        if os.geteuid() == 0 and "locked" in case.label:
            totals.setdefault(case.family, Counter())["skipped as root"] += 1
            continue
        with tempfile.TemporaryDirectory() as folder:
            outcome, message = classify(case, Path(folder))
        totals.setdefault(case.family, Counter())[outcome] += 1
        if outcome != "clear":
            print(f"{outcome}: {case.family}: {case.label}: {message[:300]}")
    columns = ("clear", "traceback", "hang", "silent", "written", "skipped as root")
    print("| family | tried | " + " | ".join(columns) + " |")
    print("|---|---" + "|---" * len(columns) + "|")
    for family, counts in list(totals.items()) + [("all", sum(totals.values(), Counter()))]:
        print(f"| {family} | {sum(counts.values())} | "
              + " | ".join(str(counts[c]) for c in columns) + " |")
