"""Domain exceptions: everything a user can cause or fix is an ``IgpsError``.

The CLI catches only these and turns them into one message and exit code 2; anything else is a bug and keeps
its traceback.
"""

from collections.abc import Iterator
from contextlib import contextmanager


def first_line(text: str | None) -> str:
    """What a one-line report of an error shows: its first non-blank line ("" for none).

    A bug's error text carries its traceback after that line (in compare.json, batch results, the run
    folder's traceback.txt); a terminal line, a table cell or a JUnit message is the line alone.
    """
    return (text or "").strip().partition("\n")[0].rstrip()


def runs_text(n: int) -> str:
    """``"1 run"``, ``"8 runs"``: a count of runs as the batch and tune-kf summaries print it."""
    return f"{n} run" if n == 1 else f"{n} runs"


def bug_line(e: BaseException, whose: str, where: str | None) -> str:
    """A bug's report after ``internal error:``: its type, first line, whose bug, where its traceback is.

    One wording for ``igps run`` (the CLI's top-level handler) and a sweep's run (its worker), so a user
    reads the same line whichever command hit the bug.
    """
    said = f"{whose}; {where}" if where else whose
    return f"{type(e).__name__}: {first_line(str(e))} (a bug in {said})"


class PluginAbort(Exception):  # noqa: N818 - named for what the plug-in did, as Interrupted is
    """Plug-in code raised what is no ``Exception``: ``SystemExit``, ``KeyboardInterrupt``, ``GeneratorExit``.

    Raised in its place where igps called the plug-in, so that it fails the run as the plug-in's bug (exit 3,
    ``whose`` naming it) instead of ending the process as if igps had finished (``sys.exit(0)``: exit 0, no
    output), passing for a Ctrl-C, or taking a sweep's finished results with it. Not an ``IgpsError``:
    nothing in the scenario can fix it.
    """

    def __init__(self, message: str, whose: str) -> None:
        super().__init__(message, whose)  # both, so that it pickles across processes
        self.whose = whose

    def __str__(self) -> str:
        return str(self.args[0])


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


class InvalidBatch(ConfigError):
    """Some scenarios or matrix points of a batch are invalid; ``problems`` has one message per problem."""

    def __init__(self, problems: list[str] | tuple[str, ...], n_runs: int) -> None:
        self.problems = list(problems)
        head = f"{len(self.problems)} problem(s) in the batch ({n_runs} run(s) expanded); nothing was run"
        super().__init__("\n".join([head, *self.problems]))


def named(message: str, source: str) -> str:
    """``message`` led by ``source`` (``<file>: <message>``), as a validation error names its file.

    A message that already starts with ``source:`` is returned unchanged: it is never named twice.
    """
    return message if message.startswith(f"{source}:") else f"{source}: {message}"


def name_source(e: IgpsError, source: str) -> None:
    """Make a run's error name the scenario it came from, in place, unless it is the run folder's.

    A run's settings are checked up front with the file named; what only the run finds (the trajectory
    takes longer than ``sim.max_duration_s``, a target out of reach, a diverged simulation) is raised deep
    inside it, where the file is not known, so the run's caller names it here. The exception keeps its
    type (and ``CartesianPathError.waypoint``): only its message changes. An ``OutputError`` is about
    where the run writes, not about the scenario, and is left as it is.
    """
    if not isinstance(e, OutputError):
        e.args = (named(str(e), source),)


@contextmanager
def naming_errors(source: str | None) -> Iterator[None]:
    """Within it, an ``IgpsError`` names ``source`` first (``name_source``); None leaves errors as raised.

    For what simulates a scenario outside ``run_scenario`` (calibrate's measuring, tune-kf's
    ``--measure-r``): its errors name the file as a run's do.
    """
    try:
        yield
    except IgpsError as e:
        if source is not None:
            name_source(e, source)
        raise


class CartesianPathError(PlanningError):
    """A Cartesian path stopped at a waypoint; ``waypoint`` is its index, counted as the message counts it.

    The index lets the caller name the field the waypoint came from (``trajectory.waypoints[i]`` or a line
    of ``trajectory.poses_file``) instead of the message's bare number.
    """

    def __init__(self, message: str, waypoint: int) -> None:
        super().__init__(message)
        self.waypoint = waypoint
