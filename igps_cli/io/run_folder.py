"""Every folder and text file igps writes: exclusive creation, atomic replacement, strict JSON.

One module so that the three rules hold everywhere, not in the places someone remembered them:

- **Folders**: a run (or compare, kf-test) folder is made with an exclusive ``mkdir`` under a unique name,
  so concurrent processes never share one; a stable folder (a batch's, a sweep's) is made if missing.
  A refusal right after (too little free space) removes the folders that were made for it while they are
  empty: never one that was there before, never one with anything in it.
- **Atomic writes**: text goes to a temporary file in the target's folder, then ``os.replace`` puts it in
  place, so a reader (or a resumed batch) never sees half a file. On any failure the temporary file is
  removed and the old file, if there was one, is left as it was.
- **Strict JSON**: no file and no ``--json`` output holds ``NaN`` or ``Infinity``, which most JSON parsers
  refuse. A non-finite number is written as ``null``, and a top-level object gets a ``"nonfinite"`` key
  mapping the dotted path of each replaced value to what it was (``"NaN"``, ``"Infinity"``,
  ``"-Infinity"``), e.g. ``{"nonfinite": {"points.0.offset_response_s": "Infinity"}}``; ``loads`` puts the
  values back. Data without non-finite numbers is written exactly as ``json.dumps`` would.

Import-light on purpose (the standard library only): every command and worker imports it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import secrets
import shutil
import tempfile
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from igps_cli.errors import OutputError

#: a run's log, in its run folder (the readers and ``igps report`` find it there when given the folder)
LOG_NAME = "log.mcap"

#: the key a top-level JSON object gets when non-finite numbers in it were written as null
NONFINITE_KEY = "nonfinite"


# ------------------------------------------------------------------------------------------- folders
def ensure_folder(path: Path) -> Path:
    """``path`` and its parents, made if missing; an ``OutputError`` names the folder when that fails."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{path}: cannot create ({e.strerror})") from None
    return path


def _make_folders(path: Path) -> list[Path]:
    """``path`` and its missing ancestors made one by one; those this call's ``mkdir`` made, deepest first.

    A folder another process makes meanwhile (``FileExistsError``) is not counted: it is not ours to remove.

    Raises:
        OutputError: a folder cannot be made (``ensure_folder``'s message).
    """
    missing = []
    folder = Path(path).absolute()
    while not os.path.lexists(folder):
        missing.append(folder)
        folder = folder.parent
    made = []
    for folder in reversed(missing):  # the outermost first
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        except OSError as e:
            raise OutputError(f"{path}: cannot create ({e.strerror})") from None
        made.append(folder)
    return made[::-1]


@contextlib.contextmanager
def folder_removed_on_refusal(path: Path) -> Iterator[Path]:
    """``path`` made (with its parents); on an ``OutputError`` in the block, the folders it made are removed.

    For a command that makes its output folder, then refuses to start (a nearly full disk): the user's
    ``--out`` is not left behind as an empty folder they never had. Only folders this call's own ``mkdir``
    made are removed, the deepest first, each only while empty (``rmdir``); the first that is not stops
    it. Never one that was there before, or that another command made at the same moment (two runs into a
    fresh ``runs/``: the refused one must not take the other's folder away).
    """
    made = _make_folders(path)
    try:
        yield Path(path)
    except OutputError:
        for folder in made:
            try:
                folder.rmdir()
            except OSError:  # not empty (another command's run folder, say): it and its ancestors stay
                break
        raise


#: refuse to start a run, or a sweep's runs, with less free space than this in the output folder
MIN_FREE_BYTES = 20_000_000


#: why a run needs its free space, as the refusal says it
RUN_LOG_NEED = "a run's log needs about 0.1 MB per simulated second"


def check_free_space(
    folder: Path, min_free_bytes: int = MIN_FREE_BYTES, *, head: str | None = None, need: str = RUN_LOG_NEED
) -> None:
    """OutputError if ``folder``'s disk has less than ``min_free_bytes`` free: said before a run, not during.

    A sweep checks once before its first run (then each run checks its own folder), so a nearly full disk
    is one message and exit 2, not a failed run per strategy or seed. ``head`` starts the message (default
    ``output folder <folder>``; a command names its option there), ``need`` says what the space is for.
    """
    free = shutil.disk_usage(folder).free
    if free < min_free_bytes:
        what_for = f"; {need}" if need else ""
        raise OutputError(
            f"{head or f'output folder {folder}'}: only {free / 1e6:.1f} MB free{what_for} "
            f"(at least {min_free_bytes / 1e6:.0f} MB are required)"
        )


def create_unique_folder(parent: Path, stem: str, *, min_free_bytes: int = 0) -> Path:
    """A fresh folder ``parent/<stem>-<UTC stamp>-<4 hex>``, made by exclusive ``mkdir``.

    Exclusive creation, not a check-then-create, is what keeps two concurrent runs out of each other's
    folder: of two processes (or threads) trying the same name exactly one succeeds, the other draws again.
    The disk is probed with a small write now, not after minutes of simulation.

    Args:
        parent: the folder to create it in (made if missing).
        stem: the name's start, e.g. ``<scenario>-<strategy>``.
        min_free_bytes: refuse (and remove the new folder) when less space than this is free.

    Raises:
        OutputError: the parent cannot be made or written, the disk is too full, or no unique name was found;
            a parent this call made is removed again while empty.
    """
    parent = Path(parent)
    with folder_removed_on_refusal(parent):
        if not os.access(parent, os.W_OK):
            raise OutputError(f"output folder {parent}: not writable")
        stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
        for _ in range(100):
            d = parent / f"{stem}-{stamp}-{secrets.token_hex(2)}"
            try:
                d.mkdir()
            except FileExistsError:
                continue
            except FileNotFoundError:
                # The parent went between its check and this mkdir (a user's rm, a cleaner): make it again.
                ensure_folder(parent)
                continue
            except OSError as e:
                raise OutputError(
                    f"output folder {parent}: cannot create a run folder ({e.strerror})"
                ) from None
            try:
                (d / ".write-test").write_bytes(b"x" * 4096)
                (d / ".write-test").unlink()
            except OSError as e:
                shutil.rmtree(d, ignore_errors=True)
                raise OutputError(f"run folder {d}: cannot write ({e.strerror})") from None
            try:
                check_free_space(parent, min_free_bytes)
            except OutputError:
                shutil.rmtree(d, ignore_errors=True)
                raise
            return d
        raise OutputError(f"output folder {parent}: could not make a unique run folder")


def write_whole_folder(parent: Path, stem: str, write: Callable[[Path], None]) -> Path:
    """A new folder whose files appear all at once: ``write(folder)`` fills a hidden folder beside it first.

    The hidden ``.<stem>-<hex>.partial`` folder is renamed to a ``create_unique_folder`` name when ``write``
    returns; on any exception (a full disk, a stop signal) it is removed and nothing appears. A process
    killed outright (SIGKILL) leaves only the hidden folder, never one that looks finished but lacks a file.

    Raises:
        OutputError: the folder cannot be made or a file cannot be written (what ``write`` raises as an
            ``OSError`` is said as one too, naming the folder).
    """
    parent = Path(parent)
    ensure_folder(parent)
    for _ in range(100):
        partial = parent / f".{stem}-{secrets.token_hex(4)}.partial"
        try:
            partial.mkdir()  # exclusive, with the mode a plain folder gets (mkdtemp's would be 0700)
            break
        except FileExistsError:
            continue
        except OSError as e:
            raise OutputError(f"output folder {parent}: cannot create a folder ({e.strerror})") from None
    else:
        raise OutputError(f"output folder {parent}: could not make a unique folder")
    final = None
    try:
        try:
            write(partial)
        except (OSError, OutputError) as e:  # named by the file's name: the hidden folder is gone
            if isinstance(e, OutputError):
                why = str(e).removeprefix(f"{partial}{os.sep}")
            else:
                why = f"{Path(e.filename).name if e.filename else stem}: cannot write ({e.strerror})"
            raise OutputError(f"output folder {parent}: {why}") from None
        final = create_unique_folder(parent, stem)  # the name, taken by exclusive mkdir, an empty folder
        # rename(2) replaces an empty folder: the files are in place at once, under the name just taken
        os.replace(partial, final)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        if final is not None:
            with contextlib.suppress(OSError):
                final.rmdir()  # still the empty folder taken for the name: the rename did not happen
        raise
    return final


#: what ``igps calibrate`` writes into its folder: all of them, or (stopped, failed) none
CALIBRATION_FILES = ("calibrated.urdf", "calibration.json", "calibration.png")

#: the name ``create_unique_folder`` gives a calibrate folder: ``<scenario>-calibrate-<UTC stamp>-<4 hex>``
_CALIBRATE_FOLDER = re.compile(r"-calibrate-\d{8}-\d{6}-[0-9a-f]{4}$")


def is_calibration_folder(folder: Path) -> bool:
    """Whether ``folder`` is (or was meant to be) one ``igps calibrate`` wrote: by its name or its files."""
    folder = Path(folder)
    return (
        folder.name.endswith(".partial")
        or bool(_CALIBRATE_FOLDER.search(folder.name))
        or any((folder / name).exists() for name in CALIBRATION_FILES[1:])
    )


def calibration_folder_problem(folder: Path) -> str | None:
    """What makes ``folder`` no whole calibrate folder, said for a user (None: it is whole).

    A folder that lacks one of its files was left by a calibrate that was stopped while writing (igps
    before it wrote folders whole) or edited by hand: the model in it was never checked by its user, and
    its warnings (a fit that did not converge, say) are in the calibration.json that may be missing.
    """
    folder = Path(folder)
    if folder.name.endswith(".partial"):
        return "a calibrate folder still being written, or left by a calibrate that was stopped; run it again"
    missing = [name for name in CALIBRATION_FILES if not (folder / name).is_file()]
    if missing:
        return (
            f"an incomplete calibrate folder (no {', '.join(missing)}: its calibrate was stopped before "
            "it finished, or the files were removed); run igps calibrate again"
        )
    try:
        read_json(folder / "calibration.json")
    except (OSError, ValueError) as e:
        return f"calibration.json cannot be read ({e}); run igps calibrate again"
    return None


def _check_nearest_folder(start: Path, head: str) -> Path:
    """The nearest existing one of ``start`` and its ancestors must be a writable folder; it is returned.

    What is missing below it is made when the output is written. ``head`` starts each message
    (``--junit report.xml``).
    """
    existing = start.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise OutputError(f"{head}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK):
        raise OutputError(f"{head}: folder {existing} is not writable")
    return existing


def check_output_file(path: Path, what: str) -> None:
    """Refuse, before any work, an output file that could not be written when the work is done.

    It must not be a folder, and its nearest existing ancestor must be a writable folder (the missing ones
    are made when the file is written). Nothing is created here.

    Raises:
        OutputError: naming ``what`` (the option, e.g. ``--junit``) and the path.
    """
    path = Path(path)
    if str(path) in ("", "."):
        raise OutputError(f"{what}: empty path")
    if path.is_dir():
        raise OutputError(f"{what} {path}: is a folder; give a file name, e.g. {path / 'report.xml'}")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{what} {path}: not writable")
    _check_nearest_folder(path.absolute().parent, f"{what} {path}")


def check_output_folder(folder: Path, what: str, min_free_bytes: int = 0) -> None:
    """Refuse, before any work, an output folder that could not be made or written when the work is done.

    For a command whose results come after minutes of simulation (``calibrate``): it must be a folder or
    not exist yet, its nearest existing ancestor a writable folder on a disk with ``min_free_bytes`` free.
    Nothing is created here.

    Raises:
        OutputError: naming ``what`` (the option, e.g. ``--out``) and the path.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{what} {folder}: is a file, not a folder")
    existing = _check_nearest_folder(folder, f"{what} {folder}")
    check_free_space(existing, min_free_bytes, head=f"{what} {folder}", need="")


def prepare_output_file(path: Path, what: str) -> None:
    """``check_output_file``, then make the file's folder and write a probe file in it, before any work.

    ``os.access`` answers yes to root for folders that refuse every file (``/proc``, ``/sys``), so only a
    real write tells; the probe is removed at once. The folder, once made, is kept (it will hold the file).

    Raises:
        OutputError: naming ``what`` (the option, e.g. ``--junit``), the path and the folder that failed.
    """
    check_output_file(path, what)
    path = Path(path)
    folder = path.absolute().parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        failed = e.filename if e.filename else folder
        raise OutputError(f"{what} {path}: cannot create its folder {failed} ({e.strerror})") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f"{what} {path}: cannot write in its folder {folder} ({e.strerror})") from None


# ------------------------------------------------------------------------------------- strict JSON
def _nonfinite_text(x: float) -> str:
    return "NaN" if math.isnan(x) else ("Infinity" if x > 0 else "-Infinity")


def strict(data: Any) -> tuple[Any, dict[str, str]]:
    """``data`` with every non-finite float replaced by None, and the dotted paths of the replaced ones.

    Tuples become lists (as ``json.dumps`` writes them); everything else is returned as it is.
    """
    replaced: dict[str, str] = {}

    def walk(x: Any, path: str) -> Any:
        if isinstance(x, float):
            if math.isfinite(x):
                return x
            replaced[path] = _nonfinite_text(x)
            return None
        if isinstance(x, dict):
            return {k: walk(v, f"{path}.{k}" if path else str(k)) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [walk(v, f"{path}.{i}" if path else str(i)) for i, v in enumerate(x)]
        return x

    return walk(data, ""), replaced


def dumps(data: Any, *, indent: int | None = None, default: Callable[[Any], Any] | None = None) -> str:
    """Strict JSON text of ``data`` (see the module docstring for how NaN and Infinity are written)."""
    clean, replaced = strict(data)
    if replaced and isinstance(clean, dict):
        clean = {**clean, NONFINITE_KEY: replaced}
    return json.dumps(clean, indent=indent, allow_nan=False, default=default)


def loads(text: str) -> Any:
    """Parse JSON, restoring the values that ``dumps`` wrote as null and listed under ``"nonfinite"``.

    Lenient on input: ``NaN`` and ``Infinity`` literals, as files of earlier igps versions hold, are read.
    """
    data = json.loads(text)
    if not isinstance(data, dict) or not isinstance(data.get(NONFINITE_KEY), dict):
        return data
    data = dict(data)
    for path, what in data.pop(NONFINITE_KEY).items():
        *head, last = path.split(".")
        node: Any = data
        try:
            for part in head:
                node = node[int(part)] if isinstance(node, list) else node[part]
            if isinstance(node, list):
                node[int(last)] = float(what.replace("Infinity", "inf"))
            else:
                node[last] = float(what.replace("Infinity", "inf"))
        except (KeyError, IndexError, ValueError, TypeError):
            continue  # a note that no longer fits the data (edited by hand): leave the null
    return data


def read_json(path: Path) -> Any:
    """A JSON file written by ``write_json`` (``OSError``/``ValueError`` propagate: callers decide)."""
    return loads(Path(path).read_text())


# ----------------------------------------------------------------------------------- atomic writes
def _process_umask() -> int:
    """The umask, read once at import (setting it is the only way to read it, so not later, in threads)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: the mode a plain ``open()`` would give a new file: mkstemp's files are 0600, so summary.json and the
#: rest were unreadable to a CI artifact reader or a Dask worker of another user on a shared disk
FILE_MODE = 0o666 & ~_process_umask()


def write_text(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` atomically: a temporary file in the same folder, then ``os.replace``.

    Raises:
        OutputError: the file cannot be written; the temporary file is gone and the old file unchanged.
    """
    path = Path(path)
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException as e:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(e, OSError):
            raise OutputError(f"{path}: cannot write ({e.strerror})") from None
        raise


def save_figure(fig: Any, path: Path, **savefig_kw: Any) -> None:
    """A matplotlib figure saved as ``write_text`` writes: a temporary file, then ``os.replace``.

    A stop signal or a full disk while the plot is saved leaves the old plot, or none, never a cut PNG.

    Raises:
        OutputError: the file cannot be written; the temporary file is gone and the old file unchanged.
    """
    path = Path(path)
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format=path.suffix.lstrip(".") or None, **savefig_kw)
        os.replace(tmp, path)
    except BaseException as e:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(e, OSError):
            raise OutputError(f"{path}: cannot write ({e.strerror})") from None
        raise


def write_json(
    path: Path, data: Any, *, indent: int | None = 2, default: Callable[[Any], Any] | None = None
) -> None:
    """Strict JSON (``dumps``), written atomically.

    The text is made before the file is touched, so data that cannot be serialised raises with the old file
    intact.
    """
    write_text(path, dumps(data, indent=indent, default=default))


def save_run_traceback(run_dir: str | os.PathLike[str] | None, text: str) -> Path | None:
    """A bug's traceback as ``traceback.txt`` in the run folder it came from (the runner tags the error).

    None when there is no such folder or it cannot be written: the caller says so, or saves it elsewhere.
    """
    if run_dir is None:
        return None
    return save_traceback(Path(run_dir) / "traceback.txt", text)


def save_traceback(path: str | os.PathLike[str], text: str) -> Path | None:
    """A bug's traceback written to ``path``; None when its folder is missing or it cannot be written.

    None rather than an error: the bug is what the user must hear of, so the caller reports it either way.
    """
    path = Path(path)
    if not path.parent.is_dir():
        return None
    try:
        write_text(path, text)
    except OutputError:
        return None
    return path
