"""pjnn_sym: CasADi design and C code generation for stochastic adaptive HONN control of
manipulators whose last joint is passive.

The method as implemented, its equations and the corrections to the printed ones are in
docs/method.md; using the toolchain is in docs/guide.md.

A design goes from :func:`make_design` through :func:`build` (derive and verify every stage)
and :func:`generate` (the generated folder in memory) to :func:`write`; :func:`run_design` does
all of it with the certificate, the plots and ``report.md``, as ``python designs/<name>.py``
does (its ``__main__`` is :func:`design_main`). :func:`run_study` runs a tracking
:class:`Scenario`; :func:`run_simulation` writes it into the report.

The workflow functions and :func:`design_main` are imported on first use: they load matplotlib
(with its Agg backend) and the command line, which ``import pjnn_sym`` alone does not.
"""

__version__ = "0.1.0"

from importlib import import_module as _import_module  # noqa: E402

from .codegen import generate, write  # noqa: E402
from .design import Design, make_design  # noqa: E402
from .errors import ModelError, PjnnSymError, ValidationError, VerificationError  # noqa: E402
from .pipeline import build  # noqa: E402
from .robot import Link, Robot, planar_inertia, rod_inertia  # noqa: E402
from .study import Scenario, run_study  # noqa: E402
from .urdf import (chain_from_urdf, chain_from_urdf_string, robot_from_urdf,  # noqa: E402
                   robot_from_urdf_string)

_LAZY = {"load_design": "workflow", "run_design": "workflow", "run_simulation": "workflow",
         "run_urdf": "workflow", "run_campaign_design": "workflow", "design_main": "cli"}

__all__ = ["Design", "make_design", "Link", "Robot", "rod_inertia", "planar_inertia",
           "robot_from_urdf", "robot_from_urdf_string", "chain_from_urdf", "chain_from_urdf_string",
           "build", "generate", "write", "Scenario", "run_study", "load_design", "run_design",
           "run_simulation", "run_urdf", "run_campaign_design", "design_main",
           "PjnnSymError", "ValidationError", "ModelError", "VerificationError", "__version__"]


def __getattr__(name: str):
    """The workflow functions and :func:`design_main`, imported when first asked for."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(_import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
