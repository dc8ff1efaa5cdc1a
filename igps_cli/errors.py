"""Domain exceptions: everything a user can cause or fix is an ``IgpsError``.

The CLI catches only these and turns them into one message and exit code 2; anything else is a bug and keeps
its traceback.
"""


class IgpsError(Exception):
    """Base class of every error igps reports to a user."""


class ConfigError(IgpsError):
    """A scenario file, a field in it, or a command-line override is invalid."""


class PlanningError(IgpsError):
    """No path or trajectory could be made for a target (unreachable, colliding, time-out)."""


class SimulationError(IgpsError):
    """The simulation diverged or could not be built (unstable settings, missing URDF)."""


class OutputError(IgpsError):
    """The run folder or a result file cannot be written."""
