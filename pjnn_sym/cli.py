"""Command line: ``pjnn-sym generate|inspect|simulate|campaign|plot-demo|urdf`` and the design
scripts' ``design_main``.

A design script defines ``design()`` returning a :class:`~pjnn_sym.Design` and ends with
``if __name__ == "__main__": design_main(design)``. This module parses the arguments and reports
failures (one line; exit code 2 for the user's input, 3 for a requirement a study measured as
failed, 1 for a bug); the work is done by
:mod:`pjnn_sym.workflow`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace

from . import __version__
from .design import Design
from .errors import PjnnSymError, RequirementError
from .study import ABLATIONS, CONTROLLERS
from .workflow import (campaign_rig, campaign_spec, design_command, generate_command,
                       inspect_design, load_design, parse_numbers, plot_demo, run_campaign_design,
                       run_design, run_simulation, run_urdf, simulation_command)

DESCRIPTION = ("Derive, verify and generate the C of a stochastic adaptive HONN controller for a "
               "manipulator whose last joint is passive, from a design script such as "
               "designs/cart_pendulum.py (or a URDF); simulate and certify it.")
DESIGN_HELP = "design script, e.g. designs/cart_pendulum.py"


def _fail(error: BaseException) -> int:
    """Report ``error`` on one line of stderr; 3 for a requirement a study measured as failed
    (its folder is written), 2 for the user's input (a named error, a filesystem fault), 1 for
    anything else (a bug: set PJNN_SYM_TRACEBACK=1 to see it)."""
    if isinstance(error, OSError):
        where = f"{error.filename}: " if error.filename else ""
        message, code = f"{where}{error.strerror or error}", 2
    elif isinstance(error, RequirementError):
        message, code = str(error), 3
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
    """The ``__main__`` of a design script: ``python designs/<name>.py [--out DIR] [--quiet]
    [--at STATE] [--allow-uncertified]``.

    Parameters
    ----------
    factory : callable
        The script's ``design()``.
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).
    allow_uncertified : bool
        The design script's own standing choice to write the folder even if the closed loop
        fails its certificate, e.g. a reference configuration shipped to compare with, not to
        deploy.

    Returns
    -------
    int
        0; on failure the process exits with :func:`_fail`'s code after one line on stderr.
    """
    parser = _Parser(description="Derive, verify and generate this design: write its folder "
                     "(the C, manifest.json, plots and report.md) in one atomic write.")
    parser.add_argument("--out", help="output folder (default generated/<name>)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.add_argument("--at", help="also print the model at a state, e.g. 'q=0,0.1,dq=0,0'")
    parser.add_argument("--allow-uncertified", action="store_true", help="write the folder even "
                        "if the closed loop fails its certificate (marked as such)")
    args = parser.parse_args(argv)
    command = design_command(sys.argv[0])

    def run() -> None:
        run_design(factory(), args.out, args.quiet, args.at, command=command,
                   allow_uncertified=allow_uncertified or args.allow_uncertified)

    code = _guard_command(run)
    if code:
        sys.exit(code)
    return 0


def _subcommand(commands, name: str, summary: str, details: str = "") -> _Parser:
    """A subcommand whose ``--help`` starts with ``summary`` (the line of the top-level help)."""
    return commands.add_parser(name, help=summary,
                               description=summary[0].upper() + summary[1:] + "." + details)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pjnn-sym`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0, or 2 for the user's input (a one-line message on stderr), 1 for an internal error,
        130 when interrupted.
    """
    parser = _Parser(prog="pjnn-sym", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"pjnn-sym {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    gen = _subcommand(commands, "generate", "derive, verify, certify and write "
                      "generated/<name>/ (or --out DIR)")
    gen.add_argument("design", help=DESIGN_HELP)
    gen.add_argument("--out", help="output folder (default generated/<name>)")
    gen.add_argument("--quiet", action="store_true", help="print nothing but errors")
    gen.add_argument("--allow-uncertified", action="store_true", help="write the folder even if "
                     "the closed loop fails its certificate (marked in the manifest and the API "
                     "header)")
    ins = _subcommand(commands, "inspect", "print the derived model and its verification",
                      " Writes nothing, unless --plots DIR is given.")
    ins.add_argument("design", help=DESIGN_HELP)
    ins.add_argument("--at", help="state for numeric values, e.g. 'q=0,0.1,dq=0,0'")
    plots = ins.add_mutually_exclusive_group()
    plots.add_argument("--plots", metavar="DIR", help="write the design's PNG plots into DIR (a "
                       "new or plain folder, not inside a generated folder); without --plots no "
                       "plot is written")
    plots.add_argument("--no-plots", dest="plots", action="store_const", const=None,
                       help="write no plot (the default; for scripts that say so)")
    sim = _subcommand(commands, "simulate", "Monte Carlo tracking study of the design's "
                      "controller against its peers; writes report.md and plots",
                      " It writes a copy of the design's generated folder with the study into "
                      "studies/<name>/ (or --out), never into generated/ unless --out names it; "
                      "it starts from generated/<name>/'s numbers and certificate where that "
                      "folder holds them. Exit code 3 when a requirement line of the study "
                      "prints FAIL (the folder is written: its report shows the measurement).")
    sim.add_argument("design", help=DESIGN_HELP)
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
    sim.add_argument("--out", help="folder to write (default studies/<name>; "
                     "--out generated/<name> replaces the shipped study)")
    sim.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    sim.add_argument("--allow-uncertified", action="store_true", help="write the folder even if "
                     "the design fails its certificate (a folder already written uncertified "
                     "for the same design stays so)")
    camp = _subcommand(commands, "campaign", "Monte Carlo campaign of the design's compiled "
                       "controller over plants x noise multiples; writes paths.parquet and "
                       "report.md")
    camp.add_argument("design", help=DESIGN_HELP)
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
    camp.add_argument("--rig", choices=("ideal", "design"), help="run behind a rig: 'design' "
                      "is the one the design is certified on (its envelope's lag, friction, "
                      "delay, jitter), 'ideal' none of them with one period of delay; the "
                      "controller then reads the design's encoders and estimator, as in the "
                      "certificate (default: no rig, the exact state)")
    camp.add_argument("--lag", help="actuator time constants in s, one per actuated joint, "
                      "e.g. 0.03 (on top of --rig; implies --rig ideal without it)")
    camp.add_argument("--viscous", help="viscous friction per joint, e.g. 1,0 (N·s/m or "
                      "N·m·s/rad)")
    camp.add_argument("--coulomb", help="Coulomb friction per joint, e.g. 1,0 (N or N·m)")
    camp.add_argument("--delay", type=int, help="periods of measurement delay")
    camp.add_argument("--jitter", type=float, help="sample-time jitter, a fraction of dt")
    camp.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    plot = _subcommand(commands, "plot-demo", "plot the CSV written by the generated C demo")
    plot.add_argument("design", help=DESIGN_HELP)
    plot.add_argument("csv", help="the demo's CSV, e.g. "
                      "generated/cart_pendulum/cart_pendulum_demo.csv")
    plot.add_argument("--out", help="PNG (default plots/c_demo.png beside the CSV)")
    imp = _subcommand(commands, "urdf", "import a URDF serial chain (passive joint last) and "
                      "derive, verify and write generated/<name>/")
    imp.add_argument("urdf", help="URDF file, e.g. ur5_robot.urdf")
    imp.add_argument("--passive", required=True, help="URDF name of the passive joint (the "
                     "last movable joint)")
    imp.add_argument("--name", required=True, help="design name (an identifier)")
    imp.add_argument("--out", help="output folder (default generated/<name>)")
    imp.add_argument("--gravity", help="gravity in the root link's frame, m/s² (default "
                     "0,0,-9.81; write --gravity=-9.81,0,0 when gx is negative)")
    imp.add_argument("--quiet", action="store_true", help="print nothing but errors")
    args = parser.parse_args(argv)
    return _guard_command(lambda: _command(args))


def _command(args) -> int:
    """Run the parsed command ``args`` (raises on failure; :func:`main` reports)."""
    if args.command == "urdf":
        run_urdf(args.urdf, args.passive, args.name, args.out, args.gravity, args.quiet)
    elif args.command == "plot-demo":
        print(f"wrote {plot_demo(args.design, args.csv, args.out)}")
    elif args.command == "inspect":
        for path in inspect_design(args.design, args.at, args.plots):
            print(f"wrote {path}")
    elif args.command == "campaign":
        design = load_design(args.design)
        spec = campaign_spec(args.paths, args.mismatch, args.noise_scale, args.seed, args.t_end,
                             args.window, args.start)
        options = {"lag": args.lag, "viscous": args.viscous, "coulomb": args.coulomb}
        options = {key: parse_numbers(f"--{key}", text) for key, text in options.items()
                   if text is not None}
        options.update(delay=args.delay, jitter=args.jitter)
        spec = replace(spec, rig=campaign_rig(design, args.rig, options))
        run_campaign_design(design, spec, args.out, args.engine, args.scheduler, args.workers,
                            args.chunk, progress=not args.quiet)
    elif args.command == "generate":
        run_design(load_design(args.design), args.out, args.quiet,
                   command=generate_command(args.design),
                   allow_uncertified=args.allow_uncertified)
    else:
        command = simulation_command(args.design, args.seeds, args.starts, args.t_end,
                                     args.mismatch, args.noise, args.controllers, args.ablation,
                                     args.encoders)
        run_simulation(load_design(args.design), args.out, args.seeds, args.mismatch,
                       args.noise, args.starts, args.t_end, args.controllers, args.quiet,
                       command, args.ablation, args.encoders, args.allow_uncertified,
                       require=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
