"""The exceptions pjnn_sym raises.

Every error a user can trigger with bad input is a :class:`ValidationError` (a ``ValueError``)
whose message names the offending field, the value given and what would be valid. Inputs that
are individually valid but describe a robot the method cannot handle raise :class:`ModelError`.
"""


class PjnnSymError(Exception):
    """Base class of every pjnn_sym error."""


class ValidationError(PjnnSymError, ValueError):
    """A field of a design, robot or option set is invalid.

    Parameters
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"links[1] (pole).inertia"``.
    problem : str
        What is wrong with the value given, including the value.
    valid : str
        What would be accepted.
    """

    def __init__(self, field: str, problem: str, valid: str):
        self.field = field
        self.problem = problem
        self.valid = valid
        super().__init__(f"{field}: {problem}; expected {valid}")


class ModelError(PjnnSymError):
    """The robot is valid but the method cannot be applied to it (e.g. no inertial coupling)."""


class VerificationError(PjnnSymError):
    """A derived quantity failed its independent check; nothing is generated from it."""


class CertificationError(PjnnSymError):
    """The closed loop failed a requirement of its design on the envelope; nothing deployable
    is written (``--allow-uncertified`` writes it marked as uncertified)."""


class RequirementError(PjnnSymError):
    """A study measured a requirement of its design as failed; its folder was written (the
    report shows the measurement) and the command line exits with code 3."""
