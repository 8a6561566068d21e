"""pjnn_sym: CasADi design and C code generation for stochastic adaptive HONN control of
manipulators whose last joint is passive (see DESIGN.md and the paper's ERRATA)."""

__version__ = "0.1.0"

from .design import Design, make_design  # noqa: E402
from .errors import ModelError, PjnnSymError, ValidationError, VerificationError  # noqa: E402
from .robot import Link, Robot, planar_inertia, rod_inertia  # noqa: E402
from .urdf import chain_from_urdf, robot_from_urdf, robot_from_urdf_string  # noqa: E402

__all__ = ["Design", "make_design", "Link", "Robot", "rod_inertia", "planar_inertia",
           "robot_from_urdf", "robot_from_urdf_string", "chain_from_urdf",
           "PjnnSymError", "ValidationError", "ModelError", "VerificationError", "__version__"]
