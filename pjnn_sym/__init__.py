"""pjnn_sym: CasADi design and C code generation for stochastic adaptive HONN control of
manipulators whose last joint is passive (see DESIGN.md and the paper's ERRATA)."""

__version__ = "0.1.0"

from .design import Design, make_design  # noqa: E402
from .errors import ModelError, PjnnSymError, ValidationError, VerificationError  # noqa: E402
from .robot import Link, Robot, planar_inertia, rod_inertia  # noqa: E402
from .urdf import (chain_from_urdf, chain_from_urdf_string, robot_from_urdf,  # noqa: E402
                   robot_from_urdf_string)

__all__ = ["Design", "make_design", "Link", "Robot", "rod_inertia", "planar_inertia",
           "robot_from_urdf", "robot_from_urdf_string", "chain_from_urdf", "chain_from_urdf_string",
           "PjnnSymError", "ValidationError", "ModelError", "VerificationError", "__version__"]
