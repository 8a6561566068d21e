"""A design: everything a design script specifies for one robot (frozen and validated).

At this stage a design names its robot; later stages add the reference model, the LQR weights
and horizon, the passive-joint target, the HONN configuration, the control period and the noise
gains. ``make_design`` is the factory design scripts call.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import validate
from .errors import ValidationError
from .robot import Robot


@dataclass(frozen=True)
class Design:
    """A validated design.

    Parameters
    ----------
    name : str
        Identifier; the generated folder is ``generated/<name>/`` and every C symbol is
        prefixed ``<name>_``.
    robot : Robot
        The manipulator, passive joint last.
    description : str
        One line shown in reports and the manifest.
    """

    name: str
    robot: Robot
    description: str = ""

    def __post_init__(self) -> None:
        validate.check_identifier("design.name", self.name)
        if not isinstance(self.robot, Robot):
            raise ValidationError("design.robot", f"{self.robot!r} is not a Robot",
                                  "a pjnn_sym.Robot")
        if not isinstance(self.description, str) or "\n" in self.description:
            raise ValidationError("design.description", f"{self.description!r}",
                                  "a one-line string")


def make_design(name: str, robot: Robot, *, description: str = "") -> Design:
    """Build a validated :class:`Design` (the factory design scripts call)."""
    return Design(name=name, robot=robot, description=description)
