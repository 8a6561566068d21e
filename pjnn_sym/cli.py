"""Command line: ``pjnn-sym generate|inspect|simulate DESIGN.py`` and the design scripts' ``main``.

A design script defines ``design()`` returning a :class:`~pjnn_sym.Design` and ends with
``if __name__ == "__main__": design_main(design)``.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import re
import runpy
import shlex
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import codegen, fileio, validate
from .design import Design, make_design
from .certify import certificate_key, certify
from .errors import CertificationError, PjnnSymError, ValidationError
from .pipeline import Build, build
from .plots import demo_plot, design_plots, read_demo_csv, study_plots
from .report import (design_report, generated_c_row, require_bounds, study_marker,
                     verification_rows, model_summary, study_checks, study_report,
                     study_table, verification_summary)
from .study import (ABLATIONS, CONTROLLERS, Scenario, check_horizon, check_noise, parse_mismatch,
                    run_study)
from .urdf import DEFAULT_GRAVITY, chain_from_urdf


def load_design(script: str | Path) -> Design:
    """Run a design script (without its ``__main__`` block) and return its ``design()``."""
    path = Path(script)
    if not path.is_file():
        raise ValidationError("DESIGN", f"{str(path)!r} is not a file",
                              "the path of a design script such as designs/cart_pendulum.py")
    # the script's folder is importable while it runs, as under `python DESIGN.py`
    folder = str(path.resolve().parent)
    sys.path.insert(0, folder)
    try:
        namespace = _guarded(path, lambda: runpy.run_path(str(path), run_name="pjnn_sym_design"))
    finally:
        sys.path.remove(folder)
    factory = namespace.get("design")
    if not callable(factory):
        raise ValidationError("DESIGN", f"{str(path)!r} defines no design() function",
                              "a script defining design() -> pjnn_sym.Design")
    result = _guarded(path, factory)
    if not isinstance(result, Design):
        raise ValidationError("DESIGN", f"design() in {str(path)!r} returned {type(result).__name__}",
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
    """Parse ``q=a,b,...,dq=c,d,...`` (``dq`` optional, default zero) into two n-vectors."""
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
    t_end = float(min(20.0, b.controller.t_end - b.lqr.weights.t0))
    return Scenario(seeds=1, starts=(0.0, 0.05), t_end=t_end, window=evaluation_window(t_end),
                    controllers=("honn", "model", "lqr"))


def report_files(b: Build, files: dict, functions, command: str, study_section: str = "",
                 closed_loop: bool = True, progress: bool = False,
                 certificate: dict | None = None) -> None:
    """Add the design's plots (``plots/*.png``) and ``report.md`` to ``files``, the contents of
    a generated folder that is then written in one atomic swap.

    Parameters
    ----------
    files : dict
        Relative path → bytes; holds ``manifest.json`` (the report names its SHA-256) and the
        generated C, which is compiled and compared with ``functions`` (the exported Functions).

    Raises
    ------
    VerificationError
        A check with a numeric bound fails (nothing is written).
    command : str
        The command line the report says it was written by.
    study_section : str
        A tracking-study section to append (its figures must already be in ``files``).
    closed_loop : bool
        Simulate the closed loop of :func:`closed_loop_scenario` (designs with a controller).
    """
    figures = design_plots(b, Path("plots"), files)
    loop, loop_figures = None, []
    if b.controller is not None and closed_loop:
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
    """The closed-loop certificate of ``b`` (None without a controller): the one in
    ``target``'s manifest if its key still holds, else :func:`~pjnn_sym.certify.certify`'s.

    Raises
    ------
    CertificationError
        The certificate did not pass and ``allow_uncertified`` is False.
    """
    if b.controller is None:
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
    """One line on a certificate: passed or not, paths, the worst point."""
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
    """Build, verify, certify and generate ``design`` into ``out`` (default
    ``generated/<name>``), with its plots and ``report.md``, all in one atomic write (a tracking
    study already in the report is kept while the design and the toolchain are unchanged).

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
        b = build(design)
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
    with _stage(quiet, "compiling and checking the C, plots and report"):
        report_files(b, files, folder.functions, command or f"python designs/{design.name}.py",
                     study, closed_loop, progress=not quiet, certificate=certificate)
    path = codegen.write(replace(folder, files=files), target)
    if not quiet:
        print(f"\nwrote {path}/: " + ", ".join(sorted(files)))
    return path


@contextlib.contextmanager
def _stage(quiet: bool, label: str):
    """Say on stderr what a long stage is doing, and how long it took (unless ``quiet``)."""
    start = time.perf_counter()
    if not quiet:
        print(f"pjnn-sym: {label} ...", file=sys.stderr, flush=True)
    yield
    if not quiet:
        print(f"pjnn-sym: {label}: {time.perf_counter() - start:.1f} s", file=sys.stderr,
              flush=True)


def _numbers(option: str, text: str) -> tuple[float, ...]:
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
    """Issue 4's window [5, 18] s, cut to the horizon (from 0 when the horizon is under 5 s)."""
    if not t_end > 0:
        raise ValidationError("--t-end", f"{t_end!r} s", "a horizon > 0 s")
    return (5.0, min(18.0, t_end)) if t_end > 5.0 else (0.0, t_end)


def run_simulation(design: Design, out: str | Path | None = None, seeds: int = 20,
                   mismatch: str = "", noise: str | None = None, starts: str = "0,0.05",
                   t_end: float = 20.0, controllers: str | None = None, quiet: bool = False,
                   command: str = "pjnn-sym simulate", ablation: bool = False,
                   encoders: bool = False, allow_uncertified: bool = False) -> Path:
    """Run the tracking study of ``design`` and write ``report.md`` and ``plots/study_*.png``
    into its generated folder (regenerated first if missing or stale); with ``ablation`` the
    HONN controller's variants of :data:`~pjnn_sym.study.ABLATIONS` run beside it; with
    ``encoders`` every controller sees the design's encoders and velocity filter (what the
    generated ``ctrl_step_q`` does) instead of the exact state."""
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
        noise=None if noise is None else _numbers("--noise", noise), seeds=seeds,
        starts=_numbers("--starts", starts), t_end=float(t_end), controllers=chosen,
        window=evaluation_window(float(t_end)))
    if scenario.noise is not None:
        check_noise(scenario.noise, design.robot.n)
    target = fileio.prepare_target(Path(out) if out is not None
                                   else Path("generated") / design.name)
    check_horizon(scenario.t_end, design.reference.weights)
    b = build(design)
    check_horizon(scenario.t_end, design.reference.weights, b.controller.t_end)
    if encoders:
        scenario = replace(scenario, sensing=b.estimator.sensing)
    certificate = certified(b, target, quiet, allow_uncertified)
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
    if not quiet:
        print(study_table(study))
        print()
        for name, passed, measured in study_checks(study, b):
            print(f"{'PASS' if passed else 'FAIL'}: {name} (measured {measured})")
        print(f"\nwrote {target}/report.md and " + ", ".join(f"plots/{p.name}" for p in figures))
    return target


def run_urdf(urdf: str | Path, passive: str, name: str, out: str | Path | None = None,
             gravity: str | None = None, quiet: bool = False, command: str | None = None
             ) -> Path:
    """Import ``urdf`` with ``passive`` as its passive joint and generate it as design ``name``
    (dynamics only: no plan, LQR or controller) into ``out`` (default ``generated/<name>``).

    Parameters
    ----------
    gravity : str, optional
        ``"gx,gy,gz"`` in m/s², in the root link's frame (default ``0,0,-9.81``).
    command : str, optional
        The command line recorded in ``report.md``.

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
    return run_design(design, out, quiet, command=command or "pjnn-sym " + shlex.join(
        ["urdf", str(urdf), "--passive", passive, "--name", name]))


def run_campaign_command(design: Design, args) -> None:
    """``pjnn-sym campaign``: validate every argument, build the design, run the campaign."""
    from .campaign import CampaignSpec, check_engine, check_out, parse_noise_scales, run_campaign

    try:
        window = tuple(float(v) for v in args.window.split(","))
    except ValueError:
        window = ()
    if len(window) != 2:
        raise ValidationError("--window", f"{args.window!r}", "two times in s, e.g. 5,18")
    spec = CampaignSpec(paths=args.paths, mismatch=tuple(args.mismatch or ("nominal",)),
                        noise_scale=parse_noise_scales(args.noise_scale), seed=args.seed,
                        t_end=args.t_end, window=window, start=args.start)
    engine = args.engine or ("dask" if args.scheduler else "local")
    check_engine(engine, args.scheduler, args.workers, args.chunk)
    check_out(fileio.prepare_plain_folder(Path(args.out), "--out"))
    if design.controller is None:
        raise ValidationError("DESIGN", f"design {design.name!r} has no controller",
                              "a design made with make_design(..., controller=...)")
    check_horizon(spec.t_end, design.reference.weights)
    for plant in spec.mismatch:
        if plant != "nominal":
            parse_mismatch(plant, design.robot)
    result = run_campaign(build(design), spec, args.out, engine=engine,
                          scheduler=args.scheduler, workers=args.workers, chunk=args.chunk,
                          progress=not args.quiet)
    if not args.quiet:
        resumed = result.table.num_rows - result.ran
        print(f"wrote {result.out / 'paths.parquet'} ({result.table.num_rows} paths"
              + (f", {resumed} resumed" if resumed else "") + f") and {result.out / 'report.md'}")


def _fail(error: BaseException) -> int:
    """Report ``error`` on one line of stderr; 2 for the user's input (a named error, a
    filesystem fault), 1 for anything else (a bug: set PJNN_SYM_TRACEBACK=1 to see it)."""
    if isinstance(error, OSError):
        where = f"{error.filename}: " if error.filename else ""
        message, code = f"{where}{error.strerror or error}", 2
    elif isinstance(error, PjnnSymError):
        message, code = str(error), 2
    else:
        message = (f"internal error ({type(error).__name__}: {str(error)[:200]}); this is a bug "
                   "in pjnn_sym, please report it with the command (PJNN_SYM_TRACEBACK=1 shows "
                   "the traceback)")
        code = 1
    print("pjnn-sym: error: " + " ".join(message.split()), file=sys.stderr)
    return code


def _guard_command(run: Callable[[], int | None]) -> int:
    """Run one command: every failure becomes one line and an exit code (:func:`_fail`)."""
    try:
        return run() or 0
    except KeyboardInterrupt:
        print("pjnn-sym: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # the command line's last line of defence: one line, no trace
        if os.environ.get("PJNN_SYM_TRACEBACK") and not isinstance(error, PjnnSymError):
            raise
        return _fail(error)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line usage error (exit 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def design_main(factory: Callable[[], Design], argv: Sequence[str] | None = None,
                allow_uncertified: bool = False) -> int:
    """``python designs/<name>.py [--out DIR] [--quiet] [--at STATE] [--allow-uncertified]``
    (``allow_uncertified``: the design script's own standing choice, e.g. a reference
    configuration shipped to compare with, not to deploy)."""
    parser = _Parser(description="Derive, verify and generate this design.")
    parser.add_argument("--out", help="output folder (default generated/<name>)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.add_argument("--at", help="also print the model at a state, e.g. 'q=0,0.1,dq=0,0'")
    parser.add_argument("--allow-uncertified", action="store_true", help="write the folder even "
                        "if the closed loop fails its certificate (marked as such)")
    args = parser.parse_args(argv)
    words = list(sys.argv[1:] if argv is None else argv)
    command = "python " + shlex.join([Path(sys.argv[0]).as_posix()] + words)
    def run() -> None:
        run_design(factory(), args.out, args.quiet, args.at, command=command,
                   allow_uncertified=allow_uncertified or args.allow_uncertified)

    code = _guard_command(run)
    if code:
        sys.exit(code)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pjnn-sym`` console script."""
    parser = _Parser(prog="pjnn-sym", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    gen = commands.add_parser("generate", help="derive, verify and write generated/<name>/")
    gen.add_argument("design", help="design script, e.g. designs/cart_pendulum.py")
    gen.add_argument("--out", help="output folder (default generated/<name>)")
    gen.add_argument("--quiet", action="store_true")
    gen.add_argument("--allow-uncertified", action="store_true", help="write the folder even if "
                     "the closed loop fails its certificate (marked in the manifest and the API "
                     "header)")
    ins = commands.add_parser("inspect", help="print the derived model and its verification")
    ins.add_argument("design", help="design script, e.g. designs/cart_pendulum.py")
    ins.add_argument("--at", help="state for numeric values, e.g. 'q=0,0.1,dq=0,0'")
    ins.add_argument("--plots", help="also write the design's PNG plots into this folder (a new "
                     "or plain folder, not inside a generated folder)")
    sim = commands.add_parser("simulate", help="Monte Carlo tracking study of the design's "
                              "controller against its peers; writes report.md and plots")
    sim.add_argument("design", help="design script, e.g. designs/cart_pendulum.py")
    sim.add_argument("--seeds", type=int, default=20, help="noise seeds per start (default 20)")
    sim.add_argument("--mismatch", default="", help="plant mis-modelling, e.g. "
                     "'cart.mass=+20%%,pole.mass=+15%%,pole.length=-5%%' (default none)")
    sim.add_argument("--noise", help="noise gains per joint, e.g. 0.01,0.001 (default the "
                     "design's)")
    sim.add_argument("--starts", default="0,0.05", help="passive-joint starts in rad "
                     "(default 0,0.05)")
    sim.add_argument("--t-end", type=float, default=20.0, help="horizon in s (default 20)")
    sim.add_argument("--controllers", help="subset of " + ",".join(CONTROLLERS)
                     + " (and of the ablation variants " + ",".join(ABLATIONS) + ")")
    sim.add_argument("--ablation", action="store_true", help="also run the HONN controller with "
                     "each part switched off: " + ", ".join(ABLATIONS))
    sim.add_argument("--encoders", action="store_true", help="feed every controller the "
                     "design's encoders and velocity filter (what ctrl_step_q does), not the "
                     "exact state")
    sim.add_argument("--out", help="generated folder (default generated/<name>)")
    sim.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    sim.add_argument("--allow-uncertified", action="store_true", help="write the folder even if "
                     "the design fails its certificate (a folder already written uncertified "
                     "for the same design stays so)")
    camp = commands.add_parser("campaign", help="Monte Carlo campaign of the design's compiled "
                               "controller over plants x noise multiples; writes paths.parquet "
                               "and report.md")
    camp.add_argument("design", help="design script, e.g. designs/cart_pendulum.py")
    camp.add_argument("--paths", type=int, required=True, help="paths per grid point")
    camp.add_argument("--mismatch", action="append", help="a plant, as simulate's --mismatch "
                      "(repeat for more; 'nominal' is the design's robot; default nominal)")
    camp.add_argument("--noise-scale", default="1", help="multiples of the design's noise "
                      "gains, e.g. 1,2,5,10 (default 1)")
    camp.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    camp.add_argument("--t-end", type=float, default=20.0, help="horizon in s (default 20)")
    camp.add_argument("--window", default="5,18", help="RMS window in s (default 5,18)")
    camp.add_argument("--start", type=float, default=0.0, help="passive-joint start (default 0)")
    camp.add_argument("--engine", choices=("local", "dask", "serial"), help="local: a Dask "
                      "LocalCluster (default); dask: the cluster at --scheduler; serial: this "
                      "process")
    camp.add_argument("--scheduler", help="address of a Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                      "(implies --engine dask)")
    camp.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    camp.add_argument("--chunk", type=int, default=256, help="paths per task (default 256)")
    camp.add_argument("--out", required=True, help="campaign folder (resumed if it holds this "
                      "campaign)")
    camp.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    plot = commands.add_parser("plot-demo", help="plot the CSV written by the generated C demo")
    plot.add_argument("design", help="design script, e.g. designs/cart_pendulum.py")
    plot.add_argument("csv", help="the demo's CSV, e.g. generated/cart_pendulum/cart_pendulum_demo.csv")
    plot.add_argument("--out", help="PNG (default plots/c_demo.png beside the CSV)")
    imp = commands.add_parser("urdf", help="import a URDF serial chain (passive joint last) and "
                              "derive, verify and write generated/<name>/")
    imp.add_argument("urdf", help="URDF file, e.g. ur5_robot.urdf")
    imp.add_argument("--passive", required=True, help="URDF name of the passive joint (the "
                     "last movable joint)")
    imp.add_argument("--name", required=True, help="design name (an identifier)")
    imp.add_argument("--out", help="output folder (default generated/<name>)")
    imp.add_argument("--gravity", help="gravity in the root link's frame, m/s² (default "
                     "0,0,-9.81; write --gravity=-9.81,0,0 when gx is negative)")
    imp.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    command = "pjnn-sym " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    return _guard_command(lambda: _command(args, command))


def _command(args, command: str) -> int:
    """Run the parsed command ``args`` (raises on failure; :func:`main` reports)."""
    if args.command == "urdf":
        run_urdf(args.urdf, args.passive, args.name, args.out, args.gravity, args.quiet,
                 command)
        return 0
    if args.command == "plot-demo":
        return _plot_demo(args)
    if args.command == "inspect" and args.plots is not None:
        plots = fileio.prepare_plain_folder(Path(args.plots), "--plots")
    design = load_design(args.design)
    if args.command == "campaign":
        run_campaign_command(design, args)
        return 0
    if args.command == "generate":
        run_design(design, args.out, args.quiet, command=command,
                   allow_uncertified=args.allow_uncertified)
    elif args.command == "simulate":
        command = (f"pjnn-sym simulate {Path(args.design).as_posix()} --seeds {args.seeds} "
                   f"--starts {args.starts} --t-end {args.t_end:g}"
                   + (f" --mismatch {args.mismatch}" if args.mismatch else "")
                   + (f" --noise {args.noise}" if args.noise else "")
                   + (f" --controllers {args.controllers}" if args.controllers else "")
                   + (" --ablation" if args.ablation else "")
                   + (" --encoders" if args.encoders else ""))
        run_simulation(design, args.out, args.seeds, args.mismatch, args.noise, args.starts,
                       args.t_end, args.controllers, args.quiet, command, args.ablation,
                       args.encoders, args.allow_uncertified)
    else:
        if args.at is not None:
            parse_state(args.at, design.robot.n)  # refused before the build
        b = build(design)
        _print_build(b, args.at)
        if args.plots is not None:
            for path in design_plots(b, plots):
                print(f"wrote {path}")
    return 0


def _plot_demo(args) -> int:
    """``pjnn-sym plot-demo DESIGN CSV [--out PNG]``: every input checked before the build; a
    PNG inside a generated folder is recorded in its SHA256SUMS."""
    csv = Path(args.csv)
    if not csv.is_file():
        raise ValidationError("csv", f"{str(csv)!r} is not a file",
                              "the CSV the demo wrote (make -C generated/<name> check)")
    out = Path(args.out) if args.out else csv.parent / "plots" / "c_demo.png"
    if out.suffix.lower() != ".png" or out.is_dir():
        raise ValidationError("--out", f"{str(out)!r} is not a .png file path",
                              "the path of the PNG to write, e.g. plots/c_demo.png")
    folder = fileio.generated_folder_of(out)
    if folder is None:
        fileio.prepare_plain_folder(out.parent, "--out")
    design = load_design(args.design)
    if design.controller is None:
        raise ValidationError("DESIGN", f"design {design.name!r} has no controller, so no demo",
                              "a design made with make_design(..., controller=...)")
    read_demo_csv(csv, design.robot.n)  # refused before the build
    b = build(design)
    if folder is None:
        print(f"wrote {demo_plot(csv, b, out)}")
        return 0
    rendered: dict = {}
    demo_plot(csv, b, out, rendered)
    relative = out.resolve().parent.relative_to(folder) / out.name
    fileio.add_files(folder, {relative.as_posix(): rendered[f"plots/{out.name}"]})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
