"""The one error family of millsim.

Every refusal inside the library is a ``MillsimError`` whose message is a single line that names
the field, the value and the limit, so the CLI, REST and Zenoh edges can pass it on verbatim.
"""


class MillsimError(Exception):
    """Base of every error millsim raises on purpose."""


class ScheduleError(MillsimError):
    """A rolling schedule that cannot be rolled (bad field, impossible geometry, no mass-flow balance)."""


class ScenarioError(MillsimError):
    """A scenario file or inline scenario that cannot be run."""


class SynthesisError(MillsimError):
    """A controller synthesis that failed (infeasible LMI, unstable closed loop)."""


class SetpointError(MillsimError):
    """A looper setpoint outside its admissible range."""


class UnknownLooper(MillsimError):
    """A looper number the mill (or segment) does not have."""
