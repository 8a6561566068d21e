"""Running a design from start to finish: load a design script, build, certify, generate and
write its folder with the report, run its tracking study or campaign, import a URDF, inspect a
model, plot the C demo.

The ``pjnn-sym`` commands and the design scripts' ``design_main`` (:mod:`pjnn_sym.cli`) are thin
calls into these functions; they are also the library's way to run a design from Python::

    from pjnn_sym import load_design, run_design

    run_design(load_design("designs/cart_pendulum.py"), "build/cart_pendulum")
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import runpy
import shlex
import sys
import sysconfig
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import codegen, fileio, ledger, validate
from .certify import certificate_key, certify
from .design import Design, make_design
from .errors import CertificationError, PjnnSymError, RequirementError, ValidationError
from .pipeline import build
from .stages import Build
from .plots import demo_plot, design_plots, read_demo_csv, study_plots
from .report import (design_report, generated_c_row, model_summary, require_bounds, study_checks,
                     study_marker, study_report, study_table, verification_rows,
                     verification_summary)
from .study import (ABLATIONS, CONTROLLERS, Scenario, check_horizon, check_noise, parse_mismatch,
                    run_study)
from .urdf import DEFAULT_GRAVITY, chain_from_urdf

_INSTALLED = ("stdlib", "platstdlib", "purelib", "platlib")  # sysconfig's library folders


def script_text(script: str | Path) -> str:
    """The path of ``script`` as a report records it: relative to the current folder when the
    script is inside it (``designs/cart_pendulum.py`` however it was spelt), else as given.

    Parameters
    ----------
    script : str or Path
        A file path.

    Returns
    -------
    str
        The path with forward slashes.
    """
    path = Path(os.path.abspath(script))
    try:
        return path.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return Path(script).as_posix()


def design_command(script: str | Path) -> str:
    """The command line a design script's run records in its report: ``python <script>``,
    without the options that do not change what is written (``--out`` says where, ``--quiet``
    and ``--at`` what is printed; the manifest records a failed certificate that
    ``--allow-uncertified`` let through), so that every run of an unchanged design writes the
    same bytes.

    Parameters
    ----------
    script : str or Path
        The design script.

    Returns
    -------
    str
    """
    return "python " + shlex.quote(script_text(script))


def generate_command(script: str | Path) -> str:
    """The command line ``pjnn-sym generate`` records in the report: ``pjnn-sym generate
    <script>``, without its options (as :func:`design_command`).

    Parameters
    ----------
    script : str or Path
        The design script.

    Returns
    -------
    str
    """
    return "pjnn-sym generate " + shlex.quote(script_text(script))


def simulation_command(script: str | Path, seeds: int = 20, starts: str = "0,0.05",
                       t_end: float = 20.0, mismatch: str = "", noise: str | None = None,
                       controllers: str | None = None, ablation: bool = False,
                       encoders: bool = False) -> str:
    """The command line ``pjnn-sym simulate`` records in the report: every option that changes
    the study, none that only says where (``--out``) or how loudly (``--quiet``).

    Parameters
    ----------
    script : str or Path
        The design script.
    seeds, starts, t_end, mismatch, noise, controllers, ablation, encoders
        The study's options, as :func:`run_simulation` takes them.

    Returns
    -------
    str
    """
    return (f"pjnn-sym simulate {script_text(script)} --seeds {seeds} "
            f"--starts {starts} --t-end {t_end:g}"
            + (f" --mismatch {mismatch}" if mismatch else "")
            + (f" --noise {noise}" if noise else "")
            + (f" --controllers {controllers}" if controllers else "")
            + (" --ablation" if ablation else "")
            + (" --encoders" if encoders else ""))


def _within(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _sibling_names(folder: Path) -> set[str]:
    """The top-level modules ``folder`` provides: its ``*.py`` files and packages."""
    names = set()
    with contextlib.suppress(OSError):
        for entry in folder.iterdir():
            if entry.suffix == ".py" and entry.is_file():
                names.add(entry.stem)
            elif (entry / "__init__.py").is_file():
                names.add(entry.name)
    return names


def _forget_shadowed(folder: Path) -> None:
    """Drop from ``sys.modules`` every cached module (and its submodules) that a module of
    ``folder`` shadows under ``python <script in folder>``: a ``helper`` imported from another
    design's folder must not stand in for this folder's ``helper.py``. Modules of the standard
    library and of installed packages, and pjnn_sym itself, are never dropped."""
    installed = [Path(p).resolve() for key, p in sysconfig.get_paths().items()
                 if key in _INSTALLED]
    for name in _sibling_names(folder) - {__name__.split(".")[0]}:
        module = sys.modules.get(name)
        where = getattr(module, "__file__", None)
        if module is None or where is None:
            continue
        path = Path(where).resolve()
        if _within(path, folder) or any(_within(path, lib) for lib in installed):
            continue
        for cached in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
            del sys.modules[cached]


def load_design(script: str | Path) -> Design:
    """Run a design script (without its ``__main__`` block) and return its ``design()``.

    The script's folder is importable while the script and its ``design()`` run, as under
    ``python DESIGN.py``: a module beside the script (imported at the top or inside
    ``design()``) is the one of that folder, not one of the same name cached from another
    design's folder.

    Parameters
    ----------
    script : str or Path
        The design script, e.g. ``designs/cart_pendulum.py``.

    Returns
    -------
    Design

    Raises
    ------
    ValidationError
        The script is not a file, fails, defines no ``design()``, or ``design()`` returns no
        Design (a ``DESIGN`` error naming the script's line).
    """
    path = Path(script)
    if not path.is_file():
        raise ValidationError("DESIGN", f"{str(path)!r} is not a file",
                              "the path of a design script such as designs/cart_pendulum.py")
    folder = path.resolve().parent
    _forget_shadowed(folder)
    sys.path.insert(0, str(folder))
    try:
        namespace = _guarded(path, lambda: runpy.run_path(str(path), run_name="pjnn_sym_design"))
        factory = namespace.get("design")
        if not callable(factory):
            raise ValidationError("DESIGN", f"{str(path)!r} defines no design() function",
                                  "a script defining design() -> pjnn_sym.Design")
        result = _guarded(path, factory)
    finally:
        sys.path.remove(str(folder))
    if not isinstance(result, Design):
        raise ValidationError("DESIGN", f"design() in {str(path)!r} returned "
                              f"{type(result).__name__}",
                              "a pjnn_sym.Design (built with make_design)")
    return result


def _guarded(path: Path, run: Callable):
    """``run()``, with any error of the user's script other than pjnn_sym's own named ones
    reported as a ``DESIGN`` error naming the script's line (not a traceback)."""
    try:
        return run()
    except PjnnSymError:
        raise
    except KeyboardInterrupt:
        raise
    except BaseException as error:  # the user's code: anything can come out of it
        frames = [f for f in traceback.extract_tb(error.__traceback__)
                  if Path(f.filename).resolve() == path.resolve()]
        where = f" (line {frames[-1].lineno})" if frames else ""
        raise ValidationError("DESIGN", f"{str(path)!r} raised {type(error).__name__}: "
                              f"{str(error)[:200]}{where}",
                              "a script that runs and whose design() returns a "
                              "pjnn_sym.Design") from None


def parse_state(text: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Parse ``q=a,b,...,dq=c,d,...`` (``dq`` optional, default zero) into two n-vectors.

    Parameters
    ----------
    text : str
        The state, e.g. ``"q=0,0.1,dq=0,0"``.
    n : int
        The number of joints.

    Returns
    -------
    q, dq : numpy.ndarray

    Raises
    ------
    ValidationError
        ``text`` is not of that form (named ``--at``).
    """
    expected = f"'q=v1,...,v{n}' optionally followed by ',dq=w1,...,w{n}'"
    pieces = re.split(r"(?:^|[,;\s])(dq|q)\s*=", text.strip())
    if pieces[0].strip(" ,;") or len(pieces) < 3:
        raise ValidationError("--at", f"{text!r} is not of the form q=...,dq=...", expected)
    values: dict[str, np.ndarray] = {}
    for key, numbers in zip(pieces[1::2], pieces[2::2]):
        if key in values:
            raise ValidationError("--at", f"{text!r} gives {key} twice", expected)
        try:
            vector = np.array([float(v) for v in numbers.strip(" ,;").split(",")])
        except ValueError:
            raise ValidationError(f"--at {key}", f"{numbers!r} is not a list of numbers",
                                  f"{n} comma-separated numbers") from None
        if vector.shape != (n,) or not np.all(np.isfinite(vector)):
            raise ValidationError(f"--at {key}", f"{numbers.strip(' ,;')!r} has {vector.size} "
                                  "value(s)", f"{n} finite comma-separated numbers")
        values[key] = vector
    if "q" not in values:
        raise ValidationError("--at", f"{text!r} gives no q", expected)
    return values["q"], values.get("dq", np.zeros(n))


def build_into(design: Design, folder: Path) -> tuple[Build, str]:
    """:func:`~pjnn_sym.pipeline.build` of ``design`` with the record of numbers of ``folder``
    (its ``numbers.json``, :mod:`pjnn_sym.ledger`; none if it has none): regenerating a folder
    keeps every recorded array the build recomputes within the ledger's tolerance. Returns the
    build and the line that says so (:func:`numbers_summary`)."""
    record = ledger.load(folder)
    b = build(design, record)
    return b, numbers_summary(b, record, folder)


def numbers_summary(b: Build, record: dict, folder: Path) -> str:
    """How many of the folder's recorded arrays the build kept, and each one it recomputed
    (the first value that differs by more than the tolerance)."""
    where = folder / ledger.LEDGER_FILE
    if not record:
        return f"numbers: {len(b.numbers)} arrays computed here ({where} holds no record yet)"
    kept = [name for name in record if name in b.numbers_margin
            and b.numbers_margin[name] <= ledger.TOLERANCE]
    largest = max(kept, key=lambda name: b.numbers_margin[name], default=None)
    closest = "" if largest is None else (
        f" (the largest miss {b.numbers_margin[largest]:.2g} of a unit, in {largest}; kept "
        f"within {ledger.TOLERANCE:g} unit of the last kept digit)")
    return (f"numbers: {len(kept)} of {len(record)} recorded arrays kept from {where}{closest}"
            + "".join(f"\n  recomputed {message}" for message in b.numbers_changed))


def _print_build(b: Build, at: str | None) -> None:
    q = dq = None
    if at is not None:
        q, dq = parse_state(at, b.dynamics.n)
    print(model_summary(b, q, dq))
    print()
    print(verification_summary(b))


def _existing_study(target: Path, manifest: bytes) -> tuple[str, dict]:
    """The tracking-study section of ``target/report.md`` and its figures, if they were written
    for ``manifest`` by this toolchain (:func:`~pjnn_sym.report.study_marker`); else nothing."""
    report, current = target / "report.md", target / "manifest.json"
    if not report.is_file() or not current.is_file() or current.read_bytes() != manifest:
        return "", {}
    text = report.read_text()
    marker = study_marker()
    if marker not in text:
        return "", {}
    figures = {f"plots/{p.name}": p.read_bytes() for p in sorted((target / "plots").glob(
        "study_*.png"))}
    return text[text.index(marker):], figures


def closed_loop_scenario(b: Build) -> Scenario:
    """The design run's own closed loop: nominal plant, the design's noise, seed 0, passive
    starts 0 and 0.05 rad, HONN against the model-based and LQR peers, up to 20 s.

    Parameters
    ----------
    b : Build
        A build with a controller.

    Returns
    -------
    Scenario
    """
    t_end = 20.0
    return Scenario(seeds=1, starts=(0.0, 0.05), t_end=t_end, window=evaluation_window(t_end),
                    controllers=("honn", "model", "lqr"))


def report_files(b: Build, files: dict, functions, command: str, study_section: str = "",
                 closed_loop: bool = True, progress: bool = False,
                 certificate: dict | None = None) -> None:
    """Add the design's plots (``plots/*.png``) and ``report.md`` to ``files``, the contents of
    a generated folder that is then written in one atomic swap.

    Parameters
    ----------
    b : Build
        The design's build.
    files : dict
        Relative path → bytes; holds ``manifest.json`` (the report names its SHA-256) and the
        generated C, which is compiled and compared with ``functions`` (the exported Functions).
    functions : sequence of casadi.Function
        The Functions the generated C exports.
    command : str
        The command line the report says it was written by.
    study_section : str
        A tracking-study section to append (its figures must already be in ``files``).
    closed_loop : bool
        Simulate the closed loop of :func:`closed_loop_scenario` (designs with a controller).
    progress : bool
        Show the closed loop's progress bar.
    certificate : dict, optional
        The closed-loop certificate the report shows.

    Raises
    ------
    VerificationError
        A check with a numeric bound fails (nothing is written).
    """
    figures = design_plots(b, Path("plots"), files)
    loop, loop_figures = None, []
    if b.control is not None and closed_loop:
        loop = run_study(b, closed_loop_scenario(b), progress=progress)
        loop_figures = study_plots(loop, b, Path("plots"), prefix="closed_loop",
                                   title="closed loop, nominal plant, seed 0", files=files)
    sha = hashlib.sha256(files["manifest.json"]).hexdigest()
    rows = verification_rows(b) + [generated_c_row(b.design.name, files, functions)]
    require_bounds(rows)
    files["report.md"] = design_report(b, command, sha, figures, loop, loop_figures,
                                       study_section, rows, certificate).encode()


def certified(b: Build, target: Path, quiet: bool = False, allow_uncertified: bool = False
              ) -> dict | None:
    """The closed-loop certificate of ``b``: the one in ``target``'s manifest if its key still
    holds, else :func:`~pjnn_sym.certify.certify`'s.

    Parameters
    ----------
    b : Build
        The design's build.
    target : Path
        The generated folder (its ``manifest.json`` may hold a certificate to reuse).
    quiet : bool
        No progress bar while certifying.
    allow_uncertified : bool
        Return a certificate that did not pass instead of refusing it.

    Returns
    -------
    dict or None
        The certificate; None for a design without a controller.

    Raises
    ------
    CertificationError
        The certificate did not pass and ``allow_uncertified`` is False (a folder already
        written uncertified for this very design stays accepted).
    """
    if b.control is None:
        return None
    folder = codegen.generate(b)
    key = certificate_key(b, folder)
    previous = None
    try:
        previous = json.loads((target / "manifest.json").read_text()).get("certificate")
    except (OSError, ValueError, AttributeError):
        previous = None
    if isinstance(previous, dict) and previous.get("key") == key:
        certificate = previous
    else:
        certificate = certify(b, folder, progress=not quiet).as_dict()
        previous = None
    # an uncertified folder already written (with --allow-uncertified) for this very design
    # stays accepted: the decision was taken when it was written
    accepted = previous is not None and previous.get("passed") is False
    if not certificate["passed"] and not (allow_uncertified or accepted):
        raise CertificationError(
            f"design {b.design.name!r} is not certified, nothing was written: "
            + "; ".join(certificate["failures"]) + ". Change the design (or its requirements "
            "and envelope), or write it marked as uncertified with --allow-uncertified")
    return certificate


def certificate_summary(certificate: dict) -> str:
    """One line on a certificate: passed or not, paths, the worst point.

    Parameters
    ----------
    certificate : dict
        A certificate as :func:`certified` returns it.

    Returns
    -------
    str
    """
    verdict = "PASSED" if certificate["passed"] else "FAILED"
    if "worst_point" not in certificate:
        return f"certificate: {verdict} ({certificate['closed_loop']})"
    worst = certificate["worst_point"]
    return (f"certificate: {verdict} on {certificate['paths']} paths, worst P(fail) <= "
            f"{certificate['fail_bound']:.3g} (95 %) at plant {worst['mismatch']!r}, noise "
            f"x{worst['noise_scale']:g}")


def run_design(design: Design, out: str | Path | None = None, quiet: bool = False,
               at: str | None = None, closed_loop: bool = True, command: str | None = None,
               allow_uncertified: bool = False) -> Path:
    """Build, verify, certify and generate ``design`` into ``out``, with its plots and
    ``report.md``, all in one atomic write (a tracking study already in the report is kept
    while the design and the toolchain are unchanged).

    Parameters
    ----------
    design : Design
        The design (:func:`~pjnn_sym.make_design`, or :func:`load_design` of a script).
    out : str or Path, optional
        The folder to write (default ``generated/<name>``).
    quiet : bool
        Print nothing (no stages, model, certificate or progress bars).
    at : str, optional
        Also print the model at this state, e.g. ``"q=0,0.1,dq=0,0"`` (:func:`parse_state`).
    closed_loop : bool
        Simulate the report's short closed loop (designs with a controller).
    command : str, optional
        The command line ``report.md`` records (default ``python designs/<name>.py``).
    allow_uncertified : bool
        Write the folder, marked uncertified, when the certificate fails.

    Returns
    -------
    Path
        The generated folder.

    Raises
    ------
    CertificationError
        The closed loop fails a requirement on the envelope (nothing is written), unless
        ``allow_uncertified``: then the folder is written, marked uncertified.
    """
    target = fileio.prepare_target(Path(out) if out is not None
                                   else Path("generated") / design.name)
    if at is not None:
        parse_state(at, design.robot.n)  # refused before the build
    with _stage(quiet, f"deriving and verifying the {design.robot.n}-joint model"
                + (", plan, LQR and controller" if design.controller is not None else "")):
        b, numbers = build_into(design, target)
    if not quiet:
        print(numbers)
    certificate = certified(b, target, quiet, allow_uncertified)
    with _stage(quiet, "generating the C"):
        folder = codegen.generate(b, certificate)
    if not quiet:
        _print_build(b, at)
        if certificate is not None:
            print("\n" + certificate_summary(certificate))
    study, study_figures = _existing_study(target, folder.files["manifest.json"])
    files = dict(folder.files)
    files.update(study_figures)
    command = command or f"python designs/{design.name}.py"
    written_by = re.search(r"^Written by `([^`]+)`", study, re.MULTILINE) if study else None
    if written_by:  # the kept study's command heads the report: the report is what it wrote
        command = written_by.group(1)
    with _stage(quiet, "compiling and checking the C, plots and report"):
        report_files(b, files, folder.functions, command, study, closed_loop,
                     progress=not quiet, certificate=certificate)
    path = codegen.write(replace(folder, files=files), target)
    if not quiet:
        print(f"\nwrote {path}/: " + ", ".join(sorted(files)))
    return path


@contextlib.contextmanager
def _stage(quiet: bool, label: str):
    """Say what a long stage is doing, and how long it took (unless ``quiet``), on stdout:
    stderr carries only the one-line error of a failure."""
    start = time.perf_counter()
    if not quiet:
        print(f"pjnn-sym: {label} ...", flush=True)
    yield
    if not quiet:
        print(f"pjnn-sym: {label}: {time.perf_counter() - start:.1f} s", flush=True)


def parse_numbers(option: str, text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers (no empty fields) for the option named ``option``."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValidationError(option, f"{text!r} is not a list of numbers",
                              "comma-separated numbers without empty fields") from None
    if not values or not all(np.isfinite(values)):
        raise ValidationError(option, f"{text!r}", "finite comma-separated numbers")
    return values


def evaluation_window(t_end: float) -> tuple[float, float]:
    """The study's evaluation window [5, 18] s, cut to the horizon (from 0 when the horizon is under 5 s).

    Parameters
    ----------
    t_end : float
        The horizon in s.

    Returns
    -------
    (float, float)
        The RMS window in s.

    Raises
    ------
    ValidationError
        ``t_end`` is not > 0 (named ``--t-end``).
    """
    if not t_end > 0:
        raise ValidationError("--t-end", f"{t_end!r} s", "a horizon > 0 s")
    return (5.0, min(18.0, t_end)) if t_end > 5.0 else (0.0, t_end)


def run_simulation(design: Design, out: str | Path | None = None, seeds: int = 20,
                   mismatch: str = "", noise: str | None = None, starts: str = "0,0.05",
                   t_end: float = 20.0, controllers: str | None = None, quiet: bool = False,
                   command: str = "pjnn-sym simulate", ablation: bool = False,
                   encoders: bool = False, allow_uncertified: bool = False,
                   require: bool = False) -> Path:
    """Run the tracking study of ``design`` and write a generated folder with the study's
    ``report.md`` and ``plots/study_*.png``.

    The folder starts from the numbers and the certificate of ``generated/<name>`` (relative to
    the working folder) where that holds a generated folder, else of ``out``: the study runs the
    controller as generated there.

    Parameters
    ----------
    design : Design
        A design with a controller.
    out : str or Path, optional
        The folder to write (default ``studies/<name>``; ``generated/<name>`` replaces the
        shipped study there).
    seeds : int
        Noise seeds per start.
    mismatch : str
        Plant mis-modelling, e.g. ``"cart.mass=+20%,pole.length=-5%"`` (default none).
    noise : str, optional
        Noise gains per joint, e.g. ``"0.01,0.001"`` (default the design's).
    starts : str
        Passive-joint starts in rad, comma-separated.
    t_end : float
        Horizon in s.
    controllers : str, optional
        Comma-separated subset of :data:`~pjnn_sym.study.CONTROLLERS` (and of the ablation
        variants); default all of them.
    quiet : bool
        No progress bar, no table.
    command : str
        The command line the report records (:func:`simulation_command`).
    ablation : bool
        Also run the HONN controller's variants of :data:`~pjnn_sym.study.ABLATIONS`.
    encoders : bool
        Every controller sees the design's encoders and velocity filter (what the generated
        ``ctrl_step_q`` does) instead of the exact state.
    allow_uncertified : bool
        Write the folder even if the design fails its certificate.
    require : bool
        Raise :class:`~pjnn_sym.errors.RequirementError` after writing the folder when a
        requirement line of the study fails (the command line's exit code 3).

    Returns
    -------
    Path
        The folder written.
    """
    if design.controller is None:
        raise ValidationError("DESIGN", f"design {design.name!r} has no controller",
                              "a design made with make_design(..., controller=...)")
    if encoders and design.sensing is None:
        raise ValidationError("--encoders", f"design {design.name!r} declares no sensing",
                              "a design made with make_design(..., sensing=dict(resolution=...))")
    chosen = tuple(c.strip() for c in controllers.split(",")) if controllers else tuple(
        c for c in CONTROLLERS if not (c == "honn_zero" and design.controller is not None
                                       and design.controller.init == "zero"))  # no duplicate
    if ablation:
        chosen = tuple(dict.fromkeys(("honn",) + chosen + tuple(ABLATIONS)))
    scenario = Scenario(
        mismatch=parse_mismatch(mismatch, design.robot),
        noise=None if noise is None else parse_numbers("--noise", noise), seeds=seeds,
        starts=parse_numbers("--starts", starts), t_end=float(t_end), controllers=chosen,
        window=evaluation_window(float(t_end)))
    if scenario.noise is not None:
        check_noise(scenario.noise, design.robot.n)
    target = fileio.prepare_target(Path(out) if out is not None
                                   else Path("studies") / design.name)
    check_horizon(scenario.t_end)
    shipped = Path("generated") / design.name  # the design as generated, where it is
    source = shipped if (shipped / "manifest.json").is_file() else target
    b, numbers = build_into(design, source)
    if not quiet:
        print(numbers)
    check_horizon(scenario.t_end)
    if encoders:
        scenario = replace(scenario, sensing=b.estimator.sensing)
    certificate = certified(b, source, quiet, allow_uncertified)
    folder = codegen.generate(b, certificate)
    study = run_study(b, scenario, progress=not quiet)
    files = dict(folder.files)
    figures = study_plots(study, b, Path("plots"), files=files)
    sha = hashlib.sha256(files["manifest.json"]).hexdigest()
    section = study_report(study, b, command, sha, figures)
    # the whole report is rewritten with the study (head and closed loop of this toolchain)
    report_files(b, files, folder.functions, command, section, progress=not quiet,
                 certificate=certificate)
    codegen.write(replace(folder, files=files), target)
    checks = study_checks(study, b)
    if not quiet:
        print(study_table(study))
        print()
        for name, passed, measured in checks:
            print(f"{'PASS' if passed else 'FAIL'}: {name} (measured {measured})")
        print(f"\nwrote {target}/report.md and " + ", ".join(f"plots/{p.name}" for p in figures))
    failed = [f"{name} (measured {measured})" for name, passed, measured in checks if not passed]
    if require and failed:
        raise RequirementError(f"{len(failed)} requirement(s) of design {design.name!r} failed "
                               f"in this study: " + "; ".join(failed)
                               + f"; the report is {target / 'report.md'}")
    return target


def run_urdf(urdf: str | Path, passive: str, name: str, out: str | Path | None = None,
             gravity: str | None = None, quiet: bool = False, command: str | None = None
             ) -> Path:
    """Import ``urdf`` with ``passive`` as its passive joint and generate it as design ``name``
    (dynamics only: no plan, LQR or controller) into ``out``.

    Parameters
    ----------
    urdf : str or Path
        The URDF file.
    passive : str
        The URDF name of the passive joint (the last movable joint).
    name : str
        The design name (an identifier).
    out : str or Path, optional
        The folder to write (default ``generated/<name>``).
    gravity : str, optional
        ``"gx,gy,gz"`` in m/s², in the root link's frame (default ``0,0,-9.81``).
    quiet : bool
        Print nothing.
    command : str, optional
        The command line recorded in ``report.md`` (default ``pjnn-sym urdf URDF --passive
        PASSIVE --name NAME``, with ``--gravity`` when given).

    Returns
    -------
    Path
        The generated folder.
    """
    valid = "three comma-separated numbers gx,gy,gz in m/s², in the root link's frame"
    vector = DEFAULT_GRAVITY
    if gravity is not None:
        fields = gravity.split(",")
        try:
            vector = tuple(float(v) for v in fields)
        except ValueError:
            raise ValidationError("--gravity", f"{gravity!r} is not a list of numbers",
                                  valid) from None
        if len(vector) != 3 or not all(np.isfinite(vector)):
            raise ValidationError("--gravity", f"{gravity!r} has {len(fields)} field(s)", valid)
    validate.check_identifier("--name", name)
    fileio.prepare_target(Path(out) if out is not None else Path("generated") / name)
    chain = chain_from_urdf(urdf, passive, gravity=vector)
    design = make_design(name, chain.robot, limits=chain.limits,
                         description=f"imported from {Path(urdf).name}, "
                         f"passive joint {passive}", source=chain.summary())
    words = ["urdf", script_text(urdf), "--passive", passive, "--name", name]
    if gravity is not None:
        words.append(f"--gravity={gravity}")
    return run_design(design, out, quiet, command=command or "pjnn-sym " + shlex.join(words))


def campaign_spec(paths: int, mismatch: list[str] | tuple[str, ...] | None = None,
                  noise_scale: str = "1", seed: int = 0, t_end: float = 20.0,
                  window: str = "5,18", start: float = 0.0):
    """The :class:`~pjnn_sym.campaign.CampaignSpec` of ``pjnn-sym campaign``'s options.

    Parameters
    ----------
    paths : int
        Paths per grid point.
    mismatch : list of str, optional
        Plants, as ``simulate``'s ``mismatch`` (default the design's robot, ``nominal``).
    noise_scale : str
        Multiples of the design's noise gains, e.g. ``"1,2,5"``.
    seed : int
        The campaign's seed.
    t_end : float
        Horizon in s.
    window : str
        The RMS window in s, e.g. ``"5,18"``.
    start : float
        Initial passive-joint position.

    Returns
    -------
    CampaignSpec

    Raises
    ------
    ValidationError
        An option is out of range (named after its flag).
    """
    from .campaign import CampaignSpec, parse_noise_scales

    try:
        times = tuple(float(v) for v in window.split(","))
    except ValueError:
        times = ()
    if len(times) != 2:
        raise ValidationError("--window", f"{window!r}", "two times in s, e.g. 5,18")
    return CampaignSpec(paths=paths, mismatch=tuple(mismatch or ("nominal",)),
                        noise_scale=parse_noise_scales(noise_scale), seed=seed, t_end=t_end,
                        window=times, start=start)


def campaign_rig(design: Design, rig: str | None = None, options: Mapping | None = None):
    """The rig of ``pjnn-sym campaign --rig`` and its overrides, or None (the ideal loop).

    Parameters
    ----------
    rig : {"ideal", "design"}, optional
        ``design``: the rig the design is certified on (``envelope=``: its lag, friction,
        delay and jitter); ``ideal``: no lag, no friction, no jitter, one period of delay.
        Without ``rig`` and ``options``: None, the exact state on an ideal actuator.
    options : mapping, optional
        Overrides of the base rig's ``lag``, ``viscous``, ``coulomb``, ``delay``, ``jitter``
        (a base of ``ideal`` where ``rig`` is None).
    """
    from .rig import RIG_OPTIONS, ideal_rig, make_rig

    options = {key: value for key, value in (options or {}).items() if value is not None}
    unknown = sorted(set(options) - set(RIG_OPTIONS))
    if unknown:
        raise ValidationError("rig options", f"{unknown}", f"some of {list(RIG_OPTIONS)}")
    if rig is None and not options:
        return None
    if rig not in (None, "ideal", "design"):
        raise ValidationError("--rig", f"{rig!r}", "'ideal' or 'design'")
    base = design.envelope.rig if rig == "design" else ideal_rig(design.robot, 1)
    merged = {key: getattr(base, key) for key in RIG_OPTIONS}  # the Rig's own fields
    merged.update(options)
    return make_rig(design.robot, merged, prefix="--")


def run_campaign_design(design: Design, spec, out: str | Path, engine: str | None = None,
                        scheduler: str | None = None, workers: int | None = None,
                        chunk: int | None = None, progress: bool = True):
    """Check every argument, build ``design`` and run (or resume) the campaign ``spec`` of its
    compiled controller into ``out``.

    Parameters
    ----------
    design : Design
        A design with a controller.
    spec : CampaignSpec
        What to run (:func:`campaign_spec`).
    out : str or Path
        The campaign folder (resumed if it holds this campaign).
    engine : {"local", "dask", "serial"}, optional
        Default ``dask`` with a ``scheduler``, else ``local``
        (:func:`~pjnn_sym.campaign.run_campaign`).
    scheduler : str, optional
        The address of a Dask scheduler.
    workers : int, optional
        Local worker processes (default one per core).
    chunk : int, optional
        Paths per task (default :data:`~pjnn_sym.campaign.DEFAULT_CHUNK`).
    progress : bool
        A progress bar, and a line on what was written.

    Returns
    -------
    CampaignResult
    """
    from .campaign import DEFAULT_CHUNK, check_engine, check_out, run_campaign

    engine = engine or ("dask" if scheduler else "local")
    chunk = DEFAULT_CHUNK if chunk is None else chunk
    check_engine(engine, scheduler, workers, chunk)
    check_out(fileio.prepare_plain_folder(Path(out), "--out"))
    if design.controller is None:
        raise ValidationError("DESIGN", f"design {design.name!r} has no controller",
                              "a design made with make_design(..., controller=...)")
    check_horizon(spec.t_end)
    for plant in spec.mismatch:
        if plant != "nominal":
            parse_mismatch(plant, design.robot)
    b, _ = build_into(design, Path("generated") / design.name)  # the C as generated there
    prog = None
    if spec.rig is not None:  # behind a rig, the controller sees what the certificate's does
        from . import runner
        from .campaign import check_friction
        from .certify import measurement_of

        try:
            check_friction(b, spec.rig)
        except ValidationError as error:  # named after the command line's option
            raise ValidationError("--coulomb" + error.field[len("envelope.coulomb"):],
                                  error.problem, error.valid) from None

        measurement = replace(measurement_of(b), delay=spec.rig.delay)
        prog = runner.artefact_program(codegen.generate(b), b, measurement)
    result = run_campaign(b, spec, out, engine=engine, scheduler=scheduler,
                          workers=workers, chunk=chunk, progress=progress, prog=prog)
    if progress:
        resumed = result.table.num_rows - result.ran
        print(f"wrote {result.out / 'paths.parquet'} ({result.table.num_rows} paths"
              + (f", {resumed} resumed" if resumed else "") + f") and {result.out / 'report.md'}")
    return result


def inspect_design(design: Design | str | Path, at: str | None = None,
                   plots: str | Path | None = None) -> list[Path]:
    """Print the derived model of ``design`` and its verification; write its PNG plots only
    when ``plots`` names a folder.

    Parameters
    ----------
    design : Design, str or Path
        A design, or its script (loaded after ``plots`` is checked).
    at : str, optional
        Also print the model at this state (:func:`parse_state`).
    plots : str or Path, optional
        A new or plain folder (not inside a generated folder) for the plots.

    Returns
    -------
    list of Path
        The plots written (none without ``plots``, or for a design without an LQR).
    """
    folder = None if plots is None else fileio.prepare_plain_folder(Path(plots), "--plots")
    if not isinstance(design, Design):
        design = load_design(design)
    if at is not None:
        parse_state(at, design.robot.n)  # refused before the build
    b = build(design)
    _print_build(b, at)
    return [] if folder is None else design_plots(b, folder)


def plot_demo(design: Design | str | Path, csv: str | Path, out: str | Path | None = None
              ) -> Path:
    """Plot the CSV the generated C demo wrote, every input checked before the build; a PNG
    inside a generated folder is recorded in its ``SHA256SUMS``.

    Parameters
    ----------
    design : Design, str or Path
        The design, or its script (loaded after ``csv`` and ``out`` are checked).
    csv : str or Path
        The demo's CSV, e.g. ``generated/cart_pendulum/cart_pendulum_demo.csv``.
    out : str or Path, optional
        The PNG (default ``plots/c_demo.png`` beside the CSV).

    Returns
    -------
    Path
        The PNG written.
    """
    csv = Path(csv)
    if not csv.is_file():
        raise ValidationError("csv", f"{str(csv)!r} is not a file",
                              "the CSV the demo wrote (make -C generated/<name> check)")
    out = Path(out) if out else csv.parent / "plots" / "c_demo.png"
    if out.suffix.lower() != ".png" or out.is_dir():
        raise ValidationError("--out", f"{str(out)!r} is not a .png file path",
                              "the path of the PNG to write, e.g. plots/c_demo.png")
    folder = fileio.generated_folder_of(out)
    if folder is None:
        fileio.prepare_plain_folder(out.parent, "--out")
    if not isinstance(design, Design):
        design = load_design(design)
    if design.controller is None:
        raise ValidationError("DESIGN", f"design {design.name!r} has no controller, so no demo",
                              "a design made with make_design(..., controller=...)")
    read_demo_csv(csv, design.robot.joint_names)  # refused before the build
    b = build(design, ledger.load(csv.parent))  # the numbers of the folder that ran the demo
    if folder is None:
        return demo_plot(csv, b, out)
    rendered: dict = {}
    demo_plot(csv, b, out, rendered)
    relative = out.resolve().parent.relative_to(folder) / out.name
    fileio.add_files(folder, {relative.as_posix(): rendered[f"plots/{out.name}"]})
    return out
