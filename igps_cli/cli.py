"""The ``igps`` command line: a thin skin over the library (parse, call one function, render, exit code).

Exit codes: 0 ok, 1 an expectation (or a run of a sweep) failed, 2 bad input, 3 a bug in igps (one line
on stderr, the traceback saved to a file), 128 + N a stop signal (130 SIGINT, 143 SIGTERM, 129 SIGHUP,
131 SIGQUIT).
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import sys
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup, TyperOption

from igps_cli.errors import ConfigError, IgpsError, bug_line, first_line, runs_text
from igps_cli.io.run_folder import dumps

if TYPE_CHECKING:
    from collections.abc import Iterable

    from rich.console import Console

    from igps_cli import config as C  # imported where used: pydantic's models are most of `--help`'s time
    from igps_cli.experiments.tuning import SearchResult


def _readable(params: list) -> list:
    """Options shown as ``--out DIR`` or ``--jobs JOBS``, flags bare, not as their Python type.

    typer prints every option's type (``<bool>``, ``<list[str]>``); an option that names its own
    ``metavar`` keeps it.
    """
    for param in params:
        if param.metavar is None and isinstance(param, TyperOption):
            param.metavar = "" if param.is_flag else (param.name or "value").upper()
        elif param.metavar is None and isinstance(param, TyperArgument):
            param.metavar = (param.name or "arg").upper() + ("..." if param.nargs != 1 else "")
    return params


class _Group(TyperGroup):
    """The root command, with :func:`_readable` options."""

    def get_params(self, ctx) -> list:
        """Every parameter, help and completion options included."""
        return _readable(super().get_params(ctx))


#: Comma-separated list options: given twice, their lists are one (``--sources a --sources b`` is ``--sources
#: a,b``, a name in both still refused as listed twice). The parser keeps only the last value of an option,
#: which would drop the first list without a word.
_JOINED_OPTIONS = frozenset({"--strategies", "--sources", "--sensors", "--model"})
#: tune-kf's sweeps (a list or a ``lo:hi:n`` range): two ranges make no one sweep, so a second is refused
_ONCE_OPTIONS = frozenset({"--q", "--q-bias", "--q-bias-rate", "--r-encoder", "--r-igps"})


def _repeated_list_options(ctx, params: list, args: list[str]) -> list[str]:
    """``args`` with each repeated list option joined into one (``_JOINED_OPTIONS``), or BadParameter.

    Only options of this command that take a value are read; another option's value (``--set --sources``)
    and everything after ``--`` are left as they are.
    """
    takes_value = {opt for p in params if isinstance(p, TyperOption) and not p.is_flag for opt in p.opts}
    lists = (_JOINED_OPTIONS | _ONCE_OPTIONS) & takes_value
    out: list[str] = []
    first: dict[str, int] = {}  # a list option's place in ``out``
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "--":
            out += args[i:]
            break
        name, eq, value = arg.partition("=")
        if name in lists and (eq or i + 1 < len(args)):
            value, step = (value, 1) if eq else (args[i + 1], 2)
            if name not in first:
                first[name] = len(out)
                out.append(f"{name}={value}")
            elif name in _ONCE_OPTIONS:
                given = out[first[name]].partition("=")[2]
                raise typer.BadParameter(
                    f"given twice ({given!r} and {value!r}): give one list a,b,c or one range lo:hi:n",
                    ctx=ctx,
                    param_hint=name,
                )
            else:
                out[first[name]] += f",{value}"
            i += step
        elif name in takes_value and not eq:
            out += args[i : i + 2]  # an option and its value, whatever the value looks like
            i += 2
        else:
            out.append(arg)
            i += 1
    return out


class _Command(TyperCommand):
    """A command whose help reads like a Unix tool's: ``run [OPTIONS] SCENARIO``, ``--out DIR``, flags bare.

    typer prints required arguments as ``{scenario}`` in the usage line. A list option given twice is one
    list (``_repeated_list_options``).
    """

    def parse_args(self, ctx, args: list[str]) -> list[str]:
        """The arguments, with repeated list options joined (or refused, for a sweep)."""
        return super().parse_args(ctx, _repeated_list_options(ctx, self.get_params(ctx), args))

    def get_params(self, ctx) -> list:
        """Every parameter, the help option included."""
        return _readable(super().get_params(ctx))

    def format_help(self, ctx, formatter) -> None:
        """The help page, with the strategies ``--strategy`` takes (built-in and installed) listed in it.

        Filled in here, when help is asked for, not when the command is defined: finding installed
        plug-ins reads every package's metadata, which a command that only runs should not pay for.
        """
        for param in self.params:
            if isinstance(param, TyperOption) and param.name == "strategy":
                param.help = _strategy_help(fusing_only=self.name == "tune-kf")
        super().format_help(ctx, formatter)

    def get_short_help_str(self, limit: int = 45) -> str:
        """The description's first sentence whole, for ``igps --help``'s list of commands.

        click cuts it to the width left beside the command's name ("...; one table..."), which drops the
        half that says what the command is for; the list wraps it onto a second line instead.
        """
        return super().get_short_help_str(limit=sys.maxsize)

    def collect_usage_pieces(self, ctx) -> list[str]:
        """``[OPTIONS]`` and the arguments by name, optional ones in brackets."""
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if isinstance(param, TyperArgument):
                name = param.metavar or (param.name or "arg").upper()
                pieces.append(name if param.required else f"[{name}]")
        return pieces


def _strategy_help(fusing_only: bool = False) -> str:
    """``--strategy``'s help: the names it takes, the built-in ones and those of installed plug-ins.

    ``fusing_only``: tune-kf's, which takes only a strategy that runs the Kalman filter.
    """
    from igps_cli.strategy_names import BUILTIN_NAMES, ENTRY_POINT_GROUP, FUSING_NAMES, plugin_names

    plugins = plugin_names()
    names = FUSING_NAMES if fusing_only else BUILTIN_NAMES
    text = "Shortcut for --set strategy=S. S" + (", one that runs the filter" if fusing_only else "")
    text += f": {', '.join(names)}"
    if plugins:  # not loaded here, so whether one reads the estimate is said when it is used
        text += f"; installed plug-ins ({ENTRY_POINT_GROUP}): {', '.join(plugins)}"
    return text + "."


class _App(typer.Typer):
    """typer.Typer whose commands are :class:`_Command` unless they say otherwise."""

    def command(self, *args, cls=None, **kwargs):
        """The decorator, with the readable help."""
        return super().command(*args, cls=cls or _Command, **kwargs)


app = _App(
    cls=_Group,
    help="Simulated experiments on end-effector (iGPS) feedback for a UR5: run, compare, tune, batch.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # Plain click help and usage errors: typer's rich panels import rich.markdown and markdown-it, which
    # doubled the time `igps --help` or a mistyped option takes to answer.
    rich_markup_mode=None,
)


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            text = version("igps")
        except PackageNotFoundError:  # a source tree on PYTHONPATH that was never installed
            text = "unknown (not installed)"
        print(f"igps {text}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """Simulated experiments on end-effector (iGPS) feedback for a UR5: run, compare, tune, batch."""


class _Console:
    """A rich Console made at its first use.

    rich and the tables cost about 35 ms of imports, which a run would otherwise pay before its first physics
    step for output printed after its last.
    """

    def __init__(self, stderr: bool) -> None:
        self._stderr = stderr
        self._console: Console | None = None

    def real(self) -> Console:
        """The rich Console itself, for what needs the object and not a proxy of it.

        A progress bar's ``Live`` enters the console as a context manager (``with console:``), and Python
        looks ``__enter__`` up on the type, never through ``__getattr__``: handed this proxy, every command
        with a progress bar failed at a terminal. rich reads ``NO_COLOR`` and ``TERM=dumb`` itself.
        """
        if self._console is None:
            from rich.console import Console

            stream = sys.stderr if self._stderr else sys.stdout
            # Piped output (CI logs, files) gets a wide table instead of rich's 80-column default.
            self._console = Console(stderr=self._stderr, width=None if stream.isatty() else 120)
            self._console.on_broken_pipe = lambda: _closed_pipe_exit(stream)  # rich's own: exit 1
        return self._console

    def __getattr__(self, name: str) -> Any:
        return getattr(self.real(), name)


console = _Console(stderr=False)
err_console = _Console(stderr=True)


class _Render:
    """``igps_cli.render`` (rich tables), imported when the first table is printed."""

    def __getattr__(self, name: str) -> Any:
        from igps_cli import render as module

        return getattr(module, name)


render = _Render()


def escape(text: str) -> str:
    """Escape rich markup; rich is imported when something is printed."""
    from rich.markup import escape as rich_escape

    return rich_escape(text)


def _in_path(text: str | Path) -> Path:
    """An input file's name; ``""`` is a slip, not the working folder (``Path("")`` is ``.``): say so."""
    if isinstance(text, Path):
        return text
    if not text.strip():
        raise typer.BadParameter("an empty file name")
    return Path(text)


ConfigArg = Annotated[
    Path, typer.Argument(help="Scenario YAML file.", show_default=False, metavar="SCENARIO", parser=_in_path)
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set", metavar="KEY=VALUE", help="Override a key by dotted path, e.g. sensors.igps.rate_hz=20."
    ),
]
#: kf-test files have other keys: their sensors are a list, set whole
KfSetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="Override a key by dotted path, e.g. duration_s=10 or sensors='[{rate_hz: 100, r: 0.01}]'.",
    ),
]


def _out_path(text: str | Path) -> Path:
    """``--out ""`` is a mistake, not the working folder (``Path("")`` is ``.``): say so (exit 2)."""
    if isinstance(text, Path):  # the default, already a path
        return text
    if not text.strip():
        raise typer.BadParameter("an empty folder name (use '.' for the working folder)")
    return Path(text)


OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out", metavar="DIR", parser=_out_path, help="Parent folder of run folders (default: runs/)."
    ),
]
SeedOpt = Annotated[int | None, typer.Option("--seed", metavar="N", help="Shortcut for --set seed=N.")]
StrategyOpt = Annotated[
    str | None, typer.Option("--strategy", metavar="S", help="Shortcut for --set strategy=S.")
]
QuietOpt = Annotated[bool, typer.Option("--quiet", help="No progress bar.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")]
ExecutorOpt = Annotated[
    str, typer.Option("--executor", help="Where runs execute: local (process pool) or dask.")
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler", help="Dask scheduler address, e.g. tcp://HOST:8786 (default: a local Dask cluster)."
    ),
]


def _fail(message: str, code: int = 2) -> typer.Exit:
    """Print the one-line error a bad input gets, and the exit to raise.

    Into a pipe or a file as plain text: rich would only strip its colour there, and its import (25 ms)
    is a tenth of what a bad input costs. The message is text, never markup (a field like
    ``joints[i]`` must print as it is).
    """
    if not sys.stderr.isatty():
        sys.stderr.write(f"error: {message}\n")
        sys.stderr.flush()
    else:
        err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def _overrides(sets: list[str] | None, seed: int | None = None, strategy: str | None = None) -> dict:
    from igps_cli import config as C

    out: dict = {}
    for item in sets or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise C.ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. sensors.igps.rate_hz=20")
        out[key.strip()] = C.parse_value(value)
    out = C.override_paths(out, Path.cwd())  # a path typed here is the shell's, as --out is
    if seed is not None:
        out["seed"] = seed
    if strategy is not None:
        out["strategy"] = strategy
    return out


def _load(path: Path, sets, seed=None, strategy=None) -> C.ScenarioConfig:
    """The validated scenario, its geometry and work checked too (before any folder is made)."""
    from igps_cli.textfile import check_file

    check_file(path, "YAML file")  # a missing or absurd file answers before the scenario models load
    from igps_cli import config as C

    cfg, layers = C.load_config_layers(path, _overrides(sets, seed, strategy))
    from igps_cli.preflight import check_scenario  # numpy and the kinematics: only for a valid scenario

    check_scenario(cfg, str(path), layers)  # a --set value's mistake is named as the command line's
    return cfg


class _SignalGuard:
    """SIGINT/SIGTERM/SIGHUP/SIGQUIT stop the work cleanly, so logs are finalized and run folders marked.

    ``simulating``: this process runs the simulation itself, so the signal is noted and the loop stops at
    its next control tick (a safe point); otherwise (a sweep waiting on workers) it stops at once.
    """

    def __init__(self, simulating: bool = False) -> None:
        self.simulating = simulating

    def __enter__(self):
        from igps_cli.signals import install, raise_interrupted, request_stop_or_force

        self._old = install(request_stop_or_force if self.simulating else raise_interrupted)
        return self

    def __exit__(self, exc_type, exc, tb):
        from igps_cli.signals import Interrupted, restore, stopping

        restore(self._old)
        if isinstance(exc, Interrupted):
            stopping(exc.signum)  # a second signal now only waits for this stop's clean-up and message
            exc.igps_during_work = True  # what ``_command`` says is kept applies: the work had begun


def _show(quiet: bool, json_: bool) -> bool:
    """A progress bar only for a person watching: not with --quiet or --json, not into a pipe."""
    return not quiet and not json_ and sys.stderr.isatty()


def _executor(kind: str, scheduler: str | None, jobs: int | None):
    from igps_cli.experiments.executors import make_executor
    from igps_cli.experiments.pool_server import runs_pool, start_worker_server

    execute = make_executor(kind, scheduler=scheduler, jobs=jobs)
    check = getattr(execute, "check", None)
    if check is not None:  # a --scheduler that is no scheduler: said before any folder is made
        check()
    if runs_pool(kind, jobs):
        start_worker_server()
    return execute


@contextmanager
def _command(interrupted: str = "stopped"):
    """Every command's error handling: an ``IgpsError`` is one message and exit 2, a signal 128 + its number.

    ``interrupted`` says what is kept after a stop signal in the work (under ``_SignalGuard``); a signal
    before the work began (while validating, say) is the bare line: no run folder is marked, none is kept.
    """
    from igps_cli.errors import InvalidBatch
    from igps_cli.signals import Interrupted

    try:
        yield
    except Interrupted as e:
        kept = f"; {interrupted}" if interrupted and getattr(e, "igps_during_work", False) else ""
        raise _fail(f"interrupted ({e}){kept}", 128 + e.signum) from None
    except Exception as e:
        stopped = _stopped_anyway()  # an error that a stop signal caused is the stop's line, not an error's
        if stopped is not None:
            raise stopped from None
        if not isinstance(e, IgpsError):
            raise
        if not isinstance(e, InvalidBatch):
            raise _fail(str(e)) from None
        for problem in e.problems:
            err_console.print(f"[bold red]invalid:[/] {escape(problem)}", highlight=False, soft_wrap=True)
        raise _fail(f"{len(e.problems)} problem(s) in the batch; nothing was run") from None
    finally:
        _warn_of_unusable_plugins()


def _warn_of_unusable_plugins() -> None:
    """One ``warning:`` line per installed plug-in strategy igps cannot use, unless the command asked for it.

    A command that asked for one failed naming it, which says it all; for any other the warning is the only
    word of it (the command itself ran without it). Said as the command's work ends, once per process.
    """
    if "igps_cli.strategies" not in sys.modules:  # nothing looked at the plug-ins
        return
    from igps_cli.strategies import unusable_unasked

    for name, why in unusable_unasked().items():
        _warn(f"{why}; strategy '{name}' left out")


def _warn(message: str) -> None:
    """A ``warning:`` line on stderr (plain text into a pipe, as ``_fail``'s error line)."""
    if sys.stderr.isatty():
        err_console.print(f"[yellow]warning:[/] {escape(message)}", highlight=False, soft_wrap=True)
    else:
        sys.stderr.write(f"warning: {message}\n")
        sys.stderr.flush()


def _stopped_anyway() -> typer.Exit | None:
    """If this process received a stop signal: its one line printed, and the exit (128 + N) to raise.

    For an error that follows the signal when the signal's own ``Interrupted`` was lost on its way
    (``signals.stop_signal``): the EOF of a fork server the same signal ended, CPython's ``TypeError`` from
    an import it cut. None when no signal came: the error is what it says.
    """
    from igps_cli.signals import stop_signal, stopping

    signum = stop_signal()
    if signum is None:
        return None
    stopping(signum)
    return _fail(f"interrupted ({signal.Signals(signum).name})", 128 + signum)


@contextmanager
def _running(
    show: bool, label: str, total: int | None = None, *, simulating: bool = False, json_: bool = False
):
    """The signal guard and the progress bar around the work; yields the bar's callback (None when hidden).

    With ``json_`` the work's own writes to stdout go to stderr (``_stdout_for_json``).
    """
    with (
        _SignalGuard(simulating=simulating),
        _stdout_for_json(json_),
        _progress(show, label, total) as callback,
    ):
        yield callback


@contextmanager
def _stdout_for_json(json_: bool):
    """With ``--json``, file descriptor 1 is stderr from the work on: stdout holds the JSON alone.

    A plug-in's print from a thread, its ``os.write(1, ...)`` or a C library's printf would otherwise land
    before the JSON (what a hook prints from this thread goes to stderr anyway, ``strategies.foreign``).
    Descriptor 1 stays on stderr until the process ends, since a thread the plug-in left running may write
    after the work; ``sys.stdout``, which the JSON is printed through, is the real stdout again. Python's
    and libc's buffers are flushed first, or what they hold would follow. Where ``sys.stdout`` is not the
    process's descriptor 1 (an in-process test runner's capture) there is nothing to move.
    """
    try:
        real = json_ and sys.stdout.fileno() == 1
    except (AttributeError, OSError, ValueError):
        real = False
    if not real:
        yield
        return
    try:
        sys.stdout.flush()
        saved = os.dup(1)
        os.dup2(2, 1)
    except (OSError, ValueError):  # no stdout at all: nothing to protect
        yield
        return
    try:
        yield
    finally:
        import ctypes

        with suppress(OSError, ValueError):
            sys.stdout.flush()
        with suppress(OSError, AttributeError):
            ctypes.CDLL(None).fflush(None)
        # Line-buffered, so that a reader gone away is found as the JSON is printed (``_stdout_reader_gone``),
        # not by the flush at exit.
        global _JSON_STDOUT_FD
        _JSON_STDOUT_FD = saved
        sys.stdout = open(  # noqa: SIM115 -- the process's stdout for the rest of its life
            saved, "w", buffering=1, encoding=sys.stdout.encoding, errors=sys.stdout.errors, closefd=True
        )


#: the real stdout's descriptor once ``--json`` moved descriptor 1 to stderr (``_stdout_for_json``)
_JSON_STDOUT_FD: int | None = None


@app.command()
def run(
    scenario: ConfigArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    seed: SeedOpt = None,
    strategy: StrategyOpt = None,
    quiet: Annotated[
        bool, typer.Option("--quiet", help="Print nothing but errors (and the JSON with --json).")
    ] = False,
    json_: JsonOpt = False,
) -> None:
    """Run one scenario and print its end-effector error summary."""
    with _command("the run folder is marked incomplete"):
        cfg = _load(scenario, set_, seed, strategy)
        from igps_cli.runner import run_scenario  # after the scenario is checked: bad input is told fast

        label = f"{cfg.name} ({cfg.strategy})"
        with _running(_show(quiet, json_), label, simulating=True, json_=json_) as tick:
            try:
                result = run_scenario(cfg, out_dir=out, progress=tick, source=str(scenario))
            except BaseException as e:
                # What ran before the error is kept: say where, on stdout as a finished run's folder is
                # (the error itself stays the one line on stderr, the same text as summary.json's).
                kept = getattr(e, "igps_run_dir", None)
                if kept is not None and not (quiet or json_):
                    from igps_cli.signals import Interrupted

                    what = "was interrupted" if isinstance(e, Interrupted) else "failed"
                    console.print(
                        f"run folder: {kept} (the run {what}: its summary.json and log.mcap hold it up to "
                        "where it stopped)",
                        highlight=False,
                        soft_wrap=True,
                    )
                raise
    summary = result.summary
    for w in () if quiet else summary.warnings or ():
        err_console.print(f"[yellow]warning:[/] {w}", highlight=False)
    if json_:
        print(
            dumps({**summary.to_dict(), "run_dir": str(result.run_dir.resolve()) if result.run_dir else None})
        )
    elif not quiet:
        console.print(render.summary_table(summary))
        console.print(f"run folder: {result.run_dir}", highlight=False)
    for e in summary.expectations or ():
        if e.ok and not quiet:
            console.print(f"[green]expectation holds:[/] {e.message}", highlight=False)
        elif not e.ok:
            err_console.print(f"[bold red]expectation failed:[/] {e.message}", highlight=False)
    if summary.expectations_failed:
        raise typer.Exit(1)


@contextmanager
def _progress(show: bool, label: str, total: int | None = None):
    """A rich progress bar (off when not a TTY or with --quiet), yielding the callback that moves it.

    Without ``total`` it shows simulated time (the callback takes seconds); with one it counts finished
    runs with an ETA (the callback takes a result).
    """
    if not show:
        yield None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    if total is None:
        columns = (
            TextColumn("{task.description}"),
            TextColumn("sim {task.completed:.1f} s"),
            TimeElapsedColumn(),
        )
    else:
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*columns, console=err_console.real(), transient=True) as bar:
        task = bar.add_task(label, total=total)
        if total is None:
            yield lambda t: bar.update(task, completed=t)
        else:
            yield lambda _result: bar.advance(task)


@app.command()
def compare(
    scenario: ConfigArg,
    strategies: Annotated[
        str | None, typer.Option("--strategies", help="Comma-separated subset, e.g. none,joint_traj.")
    ] = None,
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="Repeat over N seeds (mean ± std).")] = 1,
    sensors: Annotated[
        str | None,
        typer.Option(
            "--sensors",
            metavar="PRESETS",
            help="A sensor trade-off: every strategy under each sensors.igps preset, e.g. "
            "igps,laser_tracker,optical_cmm,mocap,kinect (or all).",
        ),
    ] = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", min=1, help="Parallel runs (default: all cores).")
    ] = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    seed: SeedOpt = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    calibrated: Annotated[
        Path | None,
        typer.Option(
            "--calibrated",
            help="An igps calibrate folder (or URDF): add calibrated none, + joint_traj, + joint_loop rows "
            "(those of them --strategies names).",
        ),
    ] = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Run every strategy on the same scenario and seed; one table like thesis Tables 6.1/6.2."""
    if sensors is not None and calibrated is not None:
        with _command(""):
            raise ConfigError("--sensors and --calibrated: choose one of the two")
    if sensors is not None:
        return _compare_sensors(
            scenario, sensors, strategies, seeds, jobs, set_, out, seed, executor, scheduler, quiet, json_
        )
    with _command("finished runs are kept"):
        execute = _executor(executor, scheduler, jobs)
        cfg = _load(scenario, set_, seed)
        from igps_cli import config as C
        from igps_cli.experiments import comparison as experiments

        names = C.option_list(strategies, "--strategies") if strategies is not None else None
        if calibrated is not None:
            experiments.calibrated_model(calibrated)  # refused before anything runs
        n_runs = experiments.count_runs(names, seeds, calibrated is not None)
        with _running(_show(quiet, json_), "runs", n_runs, json_=json_) as advance:
            result = experiments.compare(
                cfg,
                strategies=names,
                n_seeds=seeds,
                jobs=jobs,
                out_dir=out,
                on_result=advance,
                execute=execute,
                calibrated=calibrated,
                source=str(scenario),
            )
    if json_:
        # the folder too: the compare.png and compare.json a script goes on to (as calibrate --json says);
        # absolute, as run --json's run_dir: a relative --out would name it from the working folder only
        print(dumps({**experiments.compare_to_dict(result), "folder": str(result.out_dir.resolve())}))
    else:
        console.print(render.compare_table(result))
    for row in result.rows:
        _say_run_errors(row.strategy, row.errors)
    if not json_:
        console.print(
            f"compare folder: {result.out_dir}  (compare.json, compare.png, one run folder per run)",
            highlight=False,
        )
    if any(row.errors for row in result.rows):  # the same exit code with and without --json
        raise typer.Exit(1)


def _say_warnings(lines: Iterable[str]) -> None:
    """A sweep's warnings on stderr, each once (a cache file it did not trust and ran again, say)."""
    for line in dict.fromkeys(lines):
        err_console.print(f"[yellow]warning:[/] {escape(line)}", highlight=False, soft_wrap=True)


def _say_run_errors(row: str, errors: Iterable[str]) -> None:
    """A compare row's failed runs, one message each, on stderr (``executors.error_text``).

    A bug's traceback is in compare.json and the run folder's traceback.txt: on the terminal it is its
    first line; any other error is printed whole.
    """
    from igps_cli.experiments.executors import error_text

    for e in errors:
        message = escape(error_text(e))
        err_console.print(f"[bold red]{row} failed:[/] {message}", highlight=False, soft_wrap=True)


def _compare_sensors(
    scenario, sensors, strategies, seeds, jobs, set_, out, seed, executor, scheduler, quiet, json_
):
    """``compare --sensors``: the sensor trade-off table, compare.json and sensors.png."""
    from igps_cli.experiments import comparison as experiments

    with _command("finished runs are kept"):
        execute = _executor(executor, scheduler, jobs)
        cfg = _load(scenario, set_, seed)
        picked = experiments.parse_sensors(sensors)
        from igps_cli import config as C

        names = C.option_list(strategies, "--strategies") if strategies is not None else None
        total = experiments.count_runs(names, seeds) * len(picked)
        with _running(_show(quiet, json_), "runs", total, json_=json_) as advance:
            result = experiments.compare_sensors(
                cfg,
                picked,
                strategies=names,
                n_seeds=seeds,
                jobs=jobs,
                out_dir=out,
                on_result=advance,
                execute=execute,
                source=str(scenario),
            )
    if json_:
        print(dumps({**experiments.sensors_to_dict(result), "folder": str(result.out_dir.resolve())}))
        return
    console.print(render.sensor_compare_table(result))
    failed = [(sensor, row) for sensor, row in result.rows if row.errors]
    for sensor, row in failed:
        _say_run_errors(f"{sensor} {row.strategy}", row.errors)
    console.print(
        f"compare folder: {result.out_dir}  (compare.json, sensors.png, one run folder per run)",
        highlight=False,
    )
    if failed:
        raise typer.Exit(1)


@app.command()
def batch(
    paths: Annotated[
        list[Path],
        typer.Argument(
            help="Scenario files, folders (searched recursively for *.yaml), globs, or batch files "
            "(a YAML with scenarios: and matrix:).",
            show_default=False,
        ),
    ],
    matrix: Annotated[
        Path | None,
        typer.Option(
            "--matrix",
            help="Matrix YAML: strategy: [...], seed: [...], set: {dotted.key: [...]}; runs the product.",
        ),
    ] = None,
    set_: SetOpt = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", min=1, help="Parallel runs (default: all cores).")
    ] = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    out: Annotated[
        Path,
        typer.Option(
            "--out", parser=_out_path, help="Batch folder: batch.json, results/, one run folder per run."
        ),
    ] = Path("runs/batch"),
    junit: Annotated[Path | None, typer.Option("--junit", help="Write a JUnit XML report here.")] = None,
    markdown: Annotated[
        Path | None,
        typer.Option("--markdown", help="Write a Markdown summary here (for $GITHUB_STEP_SUMMARY)."),
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Skip runs whose results are already in --out.")
    ] = False,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Run many scenarios (and a matrix of variants) in parallel; exit 1 if an expectation fails.

    Every run is validated before any starts (exit 2 lists every invalid file). Results are written as
    each run finishes; --resume skips the runs already done.
    """
    from igps_cli.experiments import batch as B

    with _command("finished runs are kept, --resume continues"):
        from igps_cli.io.run_folder import check_output_file

        for option, path in (("--junit", junit), ("--markdown", markdown)):
            if path is not None:
                check_output_file(path, option)  # a folder, an unwritable path: told before the planning
        execute = _executor(executor, scheduler, jobs)
        grid = B.load_matrix(matrix) if matrix is not None else None
        plan = B.plan_batch(paths, matrix=grid, overrides=_overrides(set_))
        # before any run, not after all of them: no report may overwrite an input or a record of the batch
        B.check_reports(plan, out_dir=out, matrix_file=matrix, junit=junit, markdown=markdown)
        with _running(_show(quiet, json_), "runs", len(plan), json_=json_) as advance:
            result = B.run_batch(
                plan, out_dir=out, jobs=jobs, execute=execute, resume=resume, on_result=advance
            )
        B.write_reports(result, junit=junit, markdown=markdown)
    _say_warnings(result.warnings)
    if json_:
        print(dumps(B.result_to_dict(result)))
        raise typer.Exit(result.exit_code)
    rows = B.table_rows(result)
    console.print(render.batch_table(result, rows))
    for line in render.batch_problems(rows):
        err_console.print(line, highlight=False, soft_wrap=True)
    console.print(
        f"batch folder: {result.out_dir}  (batch.json, results/, one run folder per run)", highlight=False
    )
    raise typer.Exit(result.exit_code)


@app.command()
def validate(scenario: ConfigArg, set_: SetOpt = None) -> None:
    """Check a scenario file (or a kf-test file) without running it: values, geometry and work."""
    from igps_cli import config as C

    with _command():
        try:
            cfg = _load(scenario, set_)
        except C.KfTestFile:
            from igps_cli.experiments.kftest import load_kf_test

            load_kf_test(scenario, _overrides(set_))
            console.print(f"{scenario}: valid kf-test file (run it with `igps kf-test`)", highlight=False)
            return
    for line in render.scenario_lines(cfg, str(scenario)):
        console.print(line, highlight=False, markup=False, soft_wrap=True)


SweepOpt = Annotated[str | None, typer.Option(help="List a,b,c or log range lo:hi:n, e.g. 1e-9:1e-3:13.")]


@app.command("tune-kf")
def tune_kf(
    scenario: ConfigArg,
    q: SweepOpt = None,
    q_bias: SweepOpt = None,
    q_bias_rate: SweepOpt = None,
    r_encoder: SweepOpt = None,
    r_igps: SweepOpt = None,
    model: Annotated[str | None, typer.Option(help="Filter models to sweep, e.g. thesis,bias.")] = None,
    seeds: Annotated[int | None, typer.Option(min=1, help="Runs per point over N seeds (mean).")] = None,
    search: Annotated[
        int | None, typer.Option(min=1, help="N trials of an Optuna search instead of the grid.")
    ] = None,
    measure_r: Annotated[
        bool, typer.Option("--measure-r", help="Hold still and measure R of both sensors.")
    ] = False,
    jobs: Annotated[
        int | None, typer.Option("--jobs", min=1, help="Parallel runs (default: all cores).")
    ] = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    set_: SetOpt = None,
    strategy: StrategyOpt = None,
    out: OutOpt = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Sweep (or search) the Kalman-filter tuning on the closed loop; recommend the best setting."""
    with _command("finished points are kept, run the same command to resume"):
        execute = _executor(executor, scheduler, jobs)
        cfg = _load(scenario, set_, None, strategy)
        from igps_cli.experiments import tuning

        cfg = tuning.sweepable(cfg)
        if measure_r:
            return _print_measured_r(cfg, tuning.measure_r(cfg, source=str(scenario)), json_)
        sweeps = {
            "q": q,
            "q_bias": q_bias,
            "q_bias_rate": q_bias_rate,
            "r_encoder": r_encoder,
            "r_igps": r_igps,
        }
        grid = tuning.make_grid(cfg, sweeps, model, seeds)
        with _running(_show(quiet, json_), "runs", tuning.count_runs(grid, search)) as advance:
            kwargs = {
                "out_dir": out,
                "jobs": jobs,
                "execute": execute,
                "on_result": advance,
                "source": str(scenario),
            }
            if search:
                return _print_search(tuning.tune_search(cfg, grid, search, **kwargs), json_)
            result = tuning.tune_grid(cfg, grid, **kwargs)
    _say_warnings(result.warnings)
    if json_:
        print((result.out_dir / "tune.json").read_text())
    else:
        console.print(render.tune_table(cfg.name, cfg.strategy, result, grid, cfg.controller.rate_hz))
        resumed = result.total - result.computed
        console.print(
            f"{runs_text(result.computed)} computed"
            + (f", {resumed} resumed" if resumed > 0 else "")
            + f"; sweep folder {result.out_dir} (tune.json, tune.csv, tune.png)",
            highlight=False,
        )
    for p in result.failed:
        first = first_line(p.errors[0])
        err_console.print(  # unwrapped, as compare's: the line ends with a traceback's path
            f"[bold red]{escape(render.params_text(p.params))} failed:[/] {escape(first)}",
            highlight=False,
            soft_wrap=True,
        )
    if result.best is None:
        raise _fail("every point of the sweep failed; no setting to recommend", 1)
    if result.failed:  # like compare: a failed run is not a success
        raise typer.Exit(1)


def _print_measured_r(cfg: C.ScenarioConfig, r: dict[str, list[float]], json_: bool) -> None:
    if json_:
        print(dumps(r))
        return
    console.print(render.measured_r_table(cfg.name, r))
    enc = ", ".join(f"{v:.2e}" for v in r["encoder_var_rad2"])
    ik = ", ".join(f"{v:.2e}" for v in r["igps_ik_var_rad2"])
    console.print(f"paste into the scenario:\nkf:\n  r_encoder: [{enc}]\n  r_igps: [{ik}]", highlight=False)


def _print_search(result: SearchResult, json_: bool) -> None:
    """The search's best trial, then each failed trial's line; exit 1 if any failed, as a grid does."""
    best, folder = result.best, result.out_dir
    _say_warnings(result.warnings)
    if json_:
        failed = [
            {"trial": t.number, "params": t.params, "error": first_line(t.errors[0])} for t in result.failed
        ]
        # absolute, as compare --json's folder: a relative --out would name it from the working folder only
        data = {
            "best": best.__dict__ if best else None,
            "trials": result.finished,
            "folder": str(folder.resolve()),
        }
        print(dumps({**data, "failed": failed}, default=str))
    elif best is not None:
        console.print(
            f"best of {result.finished} finished trials: {render.params_text(best.params)}: "
            f"path RMS {best.path_rms_mm:.3f} mm, max {best.path_max_mm:.3f} mm",
            highlight=False,
        )
        console.print(f"study: {folder / 'optuna.db'}", highlight=False)
    for t in result.failed:
        err_console.print(  # unwrapped, as the grid's: the line may end with a traceback's path
            f"[bold red]trial {t.number} ({escape(render.params_text(t.params))}) failed:[/] "
            f"{escape(first_line(t.errors[0]))}",
            highlight=False,
            soft_wrap=True,
        )
    if best is None:
        raise _fail(f"no trial of the search finished (study: {folder / 'optuna.db'})", 1)
    if result.failed:
        raise typer.Exit(1)


KfConfigArg = Annotated[
    Path,
    typer.Argument(
        help="kf-test YAML file, e.g. configs/kf_delayed.yaml.", show_default=False, parser=_in_path
    ),
]


@app.command()
def calibrate(
    scenario: ConfigArg,
    poses: Annotated[int, typer.Option("--poses", help="Calibration poses to measure.")] = 30,
    holdout: Annotated[
        int, typer.Option("--holdout", min=0, help="Held-out poses, measured the same way, not fitted.")
    ] = 20,
    joints: Annotated[
        Path | None,
        typer.Option("--joints", help="YAML list of joint configurations (rad) to use instead of --poses."),
    ] = None,
    compliance: Annotated[
        bool, typer.Option("--compliance/--no-compliance", help="Identify joint compliance (gravity sag).")
    ] = True,
    settle_s: Annotated[float, typer.Option("--settle-s", help="Time at rest before measuring.")] = 1.5,
    average_window_s: Annotated[
        float,
        typer.Option("--average-window-s", help="Readings averaged per pose, after settling."),
    ] = 0.5,
    spread_rad: Annotated[
        float, typer.Option("--spread-rad", help="Widen the scenario's joint range by this (rad).")
    ] = 0.6,
    check_poses: Annotated[
        int, typer.Option("--check-poses", min=1, help="Poses at which the true geometry is compared.")
    ] = 50,
    drive_rad_s: Annotated[
        float,
        typer.Option(
            "--drive-rad-s",
            help="Drive between poses at this peak joint speed (rad/s); 0 places each pose at rest.",
        ),
    ] = 0.0,
    set_: SetOpt = None,
    seed: SeedOpt = None,
    out: OutOpt = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Calibrate the arm offline with the scenario's own sensor: calibrated.urdf for robot.controller_urdf."""
    from igps_cli.experiments import calibrate as K
    from igps_cli.io.run_folder import check_output_folder, write_whole_folder

    with _command("nothing was written"):
        cfg = _load(scenario, set_, seed)
        q_given = K.read_joints(joints) if joints is not None else None
        parent = Path(out or cfg.output.dir)
        # said now, not after the measuring and the identification (minutes with the default options)
        check_output_folder(parent, "--out" if out is not None else "output.dir", K.MIN_FREE_BYTES)
        opts = K.CalibrationOptions(
            poses=len(q_given) if q_given is not None else poses,
            holdout=holdout,
            check_poses=check_poses,
            settle_s=settle_s,
            average_window_s=average_window_s,
            spread_rad=spread_rad,
            compliance=compliance,
            drive_rad_s=drive_rad_s,
        )
        # The stage lines (the pose set, then "identifying") at a terminal and in a log alike: in a CI log
        # they are the only sign of life of a minutes-long job; a terminal adds the bar over the poses.
        say = not quiet and not json_
        with _running(_show(quiet, json_), "poses measured", opts.poses + opts.holdout) as advance:
            result = K.calibrate(
                cfg,
                opts,
                joints=q_given,
                progress=(lambda m: err_console.print(m, highlight=False)) if say else None,
                joints_source=joints,
                source=str(scenario),
                on_pose=(lambda: advance(None)) if advance is not None else None,
            )
            # still under the guard: a signal while the files are written is the one line too, and the
            # three files appear together or (stopped, a full disk) not at all
            folder = write_whole_folder(parent, f"{cfg.name}-calibrate", lambda d: K.write_outputs(result, d))
    if json_:
        print(K.result_json(result, folder))
        return
    console.print(render.calibration_table(result))
    for line in () if quiet else result.warnings:
        err_console.print(f"[yellow]warning:[/] {escape(line)}", highlight=False)
    # quoted for a shell: a folder with a space (or a $) in its name is one argument, as typed
    hint = shlex.quote(f"robot.controller_urdf={folder / 'calibrated.urdf'}")
    console.print(
        f"calibration folder: {folder}  (calibrated.urdf, calibration.json, calibration.png); "
        f"use it with --set {hint}",
        highlight=False,
        soft_wrap=True,
    )


@app.command()
def budget(
    scenario: ConfigArg,
    strategy: StrategyOpt = None,
    sources: Annotated[
        str | None, typer.Option("--sources", help="Comma-separated subset, e.g. payload,sensor_latency.")
    ] = None,
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="Average over N seeds.")] = 1,
    jobs: Annotated[
        int | None, typer.Option("--jobs", min=1, help="Parallel runs (default: all cores).")
    ] = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Where the residual error comes from: each error source removed, and alone, against the full run."""
    with _command("finished runs are kept; the same command resumes"):
        execute = _executor(executor, scheduler, jobs)
        cfg = _load(scenario, set_, None, strategy)
        from igps_cli import config as C
        from igps_cli.experiments import budget as B

        picked = B.pick_sources(C.option_list(sources, "--sources") if sources is not None else None)
        n_runs = len(B.plan(cfg, picked, str(scenario))) * seeds  # refusals name the file
        with _running(_show(quiet, json_), "runs", n_runs, json_=json_) as advance:
            try:
                result = B.run_budget(
                    cfg,
                    sources=picked,
                    n_seeds=seeds,
                    jobs=jobs,
                    out_dir=out,
                    execute=execute,
                    on_result=advance,
                    source=str(scenario),
                )
            except B.RunsFailed as e:  # a run's bug is igps's (or a plug-in's): exit 3, as batch's
                if not e.bug:
                    raise
                raise _fail(str(e), EXIT_INTERNAL) from None
    _say_warnings(result.warnings)
    if json_:
        print(dumps(result.to_dict()))
        return
    console.print(render.budget_table(result))
    console.print(f"budget folder: {result.out_dir}  (budget.json, budget.png, runs/)", highlight=False)


@app.command("kf-test")
def kf_test(
    config: KfConfigArg,
    set_: KfSetOpt = None,
    seed: SeedOpt = None,
    out: OutOpt = None,
    json_: JsonOpt = False,
) -> None:
    """The thesis's Kalman-filter tests (section 5.2): RMS error of each sensor and of the fused output."""
    from igps_cli.experiments.kftest import load_kf_test, run_kf_test

    with _command("the run folder is marked incomplete"):
        cfg = load_kf_test(config, _overrides(set_, seed))
        with _SignalGuard(simulating=True):
            result = run_kf_test(cfg, out_dir=out, source=str(config))
    if json_:
        print(dumps(result.summary))
        return
    console.print(render.kf_test_table(result))
    console.print(  # the prediction is the live filter's (the fused row), not the after-arrival value's
        f"the live filter's own covariance predicts RMS {result.rms_predicted:.4f}; "
        f"after all readings arrived: RMS {result.rms_final:.4f}",
        highlight=False,
    )
    for line in result.warnings:
        err_console.print(f"[yellow]warning:[/] {line}", highlight=False)
    console.print(f"run folder: {result.run_dir}", highlight=False)


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="A run folder or its log.mcap.", show_default=False)],
    json_: JsonOpt = False,
    no_plot: Annotated[
        bool, typer.Option("--no-plot", help="Do not write report.png (e.g. a read-only run folder).")
    ] = False,
) -> None:
    """Recompute a run's metrics and plots from its log alone, and check them against summary.json."""
    from igps_cli.report import BROKEN_LOG
    from igps_cli.report import report as make_report

    with _command():
        r = make_report(run_dir, plot=not no_plot)
    if r.integrity != "complete":
        err_console.print(
            f"[yellow]warning:[/] {escape(str(r.log))}: {r.integrity} ({BROKEN_LOG[r.integrity]}); "
            "the metrics are rebuilt from its readable part",
            highlight=False,
            soft_wrap=True,
        )
    _say_warnings(r.warnings)
    if json_:
        print(
            dumps(
                {
                    "metrics": r.metrics.to_dict(),
                    "max_difference_mm": r.max_difference_mm,
                    "disagreeing": [d.to_dict() for d in r.disagreeing],
                }
            )
        )
    else:
        console.print(render.report_table(r))
        if r.max_difference_mm is None:
            console.print("no summary.json metrics to compare with", highlight=False)
        else:
            console.print(
                f"summary.json ({r.summary_status}): largest difference {r.max_difference_mm:.2e} mm",
                highlight=False,
            )
        if r.plot:
            console.print(f"plot: {r.plot}", highlight=False)
    if r.disagreeing:
        err_console.print("[bold red]the log and summary.json disagree:[/]")
        for d in r.disagreeing:
            theirs, mine = render.json_value(d.summary), render.json_value(d.log)
            err_console.print(
                f"  {d.metric}: summary.json {theirs}, the log {mine}",
                highlight=False,
                markup=False,
                soft_wrap=True,
            )
        raise typer.Exit(1)


@app.command()
def schema(
    kf_test: Annotated[
        bool, typer.Option("--kf-test", help="The schema of kf-test files (kind: kf_test) instead.")
    ] = False,
) -> None:
    """Print the JSON Schema of scenario files (for editors' YAML autocompletion)."""
    if kf_test:
        # a kf-test file is no scenario: the scenario schema flags every one of its keys
        from igps_cli.experiments.kftest import KfTestConfig

        print(json.dumps(KfTestConfig.model_json_schema(), indent=2))
        return
    from igps_cli import config as C

    with _command():  # the schema holds the installed plug-ins' sections: a broken one is a message
        text = json.dumps(C.json_schema(), indent=2)
    print(text)


#: exit code of a bug in igps (an exception that is not an ``IgpsError``): CI tells it from a failed check
EXIT_INTERNAL = 3


def _save_traceback(e: BaseException) -> Path | None:
    """The traceback in the run folder the error came from (``runner`` tags it), else in a temp file."""
    import tempfile
    import traceback

    from igps_cli.io.run_folder import save_run_traceback

    text = "".join(traceback.format_exception(e))
    saved = save_run_traceback(getattr(e, "igps_run_dir", None), text)
    if saved is not None:
        return saved
    try:
        fd, name = tempfile.mkstemp(prefix="igps-traceback-", suffix=".txt")
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        return Path(name)
    except OSError:
        return None


#: library warnings a user cannot act on (numpy's "mean of empty slice" over failed runs, matplotlib's
#: "no artists" for an empty plot): igps says what went wrong in its own messages instead
#: and the resource tracker's "leaked semaphore objects" after a killed parent (it frees them itself)
_QUIET_WARNINGS = (
    "ignore::RuntimeWarning",
    "ignore::UserWarning:matplotlib",
    "ignore::UserWarning:multiprocessing.resource_tracker",
)


def _quiet_library_warnings() -> None:
    """Silence ``_QUIET_WARNINGS`` here and, through ``PYTHONWARNINGS``, in every worker process."""
    import warnings

    if sys.warnoptions or os.environ.get("PYTHONWARNINGS"):
        return  # the user asked for their own filters (-W, PYTHONWARNINGS): keep them
    os.environ["PYTHONWARNINGS"] = ",".join(_QUIET_WARNINGS)
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    warnings.filterwarnings("ignore", category=UserWarning, module="matplotlib")


def _closed_pipe_exit(stream) -> NoReturn:
    """The reader of ``stream`` went away (``igps compare … | head -1``): exit as SIGPIPE would, silently.

    128 + 13, not 1 (igps's exit code of a failed expectation); what is still to be printed goes to
    /dev/null, so that Python's flush at exit raises no BrokenPipeError of its own.
    """
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, stream.fileno())
    raise SystemExit(128 + signal.SIGPIPE)


def _stdout_reader_gone() -> bool:
    """Whether stdout is a pipe whose reading end is closed (poll reports POLLERR on its writing end)."""
    import select

    try:
        poller = select.poll()
        fd = _JSON_STDOUT_FD if _JSON_STDOUT_FD is not None else sys.__stdout__.fileno()
        poller.register(fd, select.POLLOUT)
        return any(events & select.POLLERR for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no stdout, or not a file descriptor
        return False


#: the commands that run their jobs on a process pool (``_executor``)
POOL_COMMANDS = frozenset({"compare", "batch", "tune-kf", "budget"})


def _pool_ahead(args: list[str]) -> bool:
    """Whether this command line will run a local process pool: then its fork server starts before typer.

    The server's second of imports (the runner, toppra, scipy) then runs on the other core while this
    process imports typer and the scenario models and validates, instead of after: the first runs of a
    sweep start about half a second sooner. A guess from the raw arguments, erring towards no: a wrong yes
    costs one idle server that exits with igps; ``_executor`` starts the server anyway when a pool runs.
    """
    if not args or args[0] not in POOL_COMMANDS or "--help" in args:
        return False
    options: dict[str, str] = {}
    for i, arg in enumerate(args):
        name, eq, value = arg.partition("=")
        if name in ("--jobs", "--executor", "--scheduler"):
            options[name] = value if eq else (args[i + 1] if i + 1 < len(args) else "")
    from igps_cli.experiments.pool_server import runs_pool

    jobs = options.get("--jobs")
    if "--scheduler" in options or (jobs is not None and not (jobs.isdigit() and int(jobs) >= 1)):
        return False  # a cluster's workers, or a value typer will refuse
    return runs_pool(options.get("--executor", "local"), int(jobs) if jobs is not None else None)


def main() -> None:
    """Console-script entry point: exit 0/1/2, 3 for a bug (one line, the traceback saved), 128+N a signal."""
    # Bullet and ur-analytic-ik write warnings to C-level stdout; keep our stdout for tables and JSON.
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    # One OpenBLAS thread (read when numpy loads, below; inherited by every worker), unless the user set a
    # number. igps's products are 6- and 12-square, below OpenBLAS's threading threshold, yet its idle
    # workers spin after the few larger calls: 0.2-0.25 s of CPU a run of configs/joint_traj.yaml, taken
    # from the run beside it in a sweep (two runs at once were 5 % slower each; the numbers are the same,
    # `make same`). Dask sets the same for its workers.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    _quiet_library_warnings()
    from igps_cli.signals import Interrupted, install, raise_interrupted, stop_signal, stopping

    # ``igps_cli.__main__`` installed these before typer was imported; a caller of this function may not have
    install(raise_interrupted)
    try:
        try:
            if _pool_ahead(sys.argv[1:]):
                from igps_cli.experiments.pool_server import start_worker_server

                start_worker_server()
            app()
        except Interrupted as e:  # outside a command's work: parsing, or printing its results (all written)
            stopping(e.signum)
            raise SystemExit(_fail(f"interrupted ({e})", 128 + e.signum).exit_code) from None
        except SystemExit as e:
            # typer answers a write to a closed pipe (``igps compare … | head -1``) with a silent exit 1,
            # which is igps's exit code of a failed expectation: the reader went away, as SIGPIPE says
            # (Python ignores the signal itself, so that a closed socket or worker pipe raises instead)
            if e.code == 1 and _stdout_reader_gone():
                raise SystemExit(128 + signal.SIGPIPE) from None
            signum = stop_signal()
            if signum is not None and e.code != 128 + signum:
                # The handler raised, and something swallowed its Interrupted on the way (CPython loses an
                # exception raised inside an import that fails, under a library's `except ImportError`): the
                # command ran on to its end. It was still told to stop: it says so, and exits as the signal.
                raise SystemExit(
                    _fail(f"interrupted ({signal.Signals(signum).name})", 128 + signum).exit_code
                ) from None
            raise
        except KeyboardInterrupt:  # Ctrl-C where a library put back Python's own handler: nothing to keep
            err_console.print("[bold red]error:[/] interrupted (SIGINT)", highlight=False)
            sys.exit(130)
        except Exception as e:
            stopped = _stopped_anyway()
            if stopped is not None:
                raise SystemExit(stopped.exit_code) from None
            from igps_cli.strategies import culprit

            saved = _save_traceback(e)
            where = f"traceback saved to {saved}" if saved else "the traceback could not be saved"
            err_console.print(
                f"[bold red]internal error:[/] {escape(bug_line(e, culprit(e), where))}",
                highlight=False,
                soft_wrap=True,
            )
            sys.exit(EXIT_INTERNAL)
    except SystemExit as e:
        if "igps_cli.strategies" in sys.modules:
            from igps_cli.strategies import plugins_loaded

            if plugins_loaded():  # its threads may outlive the command
                from igps_cli.strategies.foreign import exit_past_stray_threads

                exit_past_stray_threads(e.code)
        raise
