"""Reading a small text file safely, with no heavy import.

The CLI checks a scenario's path with it before it imports the scenario models, so "no such file" answers
at once.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from igps_cli.errors import ConfigError

#: A scenario, a poses file or a kf-test file is text of a few kB; 2 MB bounds what a mistake can cost.
MAX_CONFIG_BYTES = 2_000_000


def resolved(path: Path | str) -> Path:
    """``path`` absolute, its symbolic links followed as far as they go: ``Path.resolve`` without its error.

    ``Path.resolve`` raises RuntimeError ("Symlink loop") on a link that leads back to itself, which is no
    IgpsError (a bug's exit 3). Here the loop stays in the path, and the file checks that follow name it as
    a loop (``file_problem``), with the field that named it.
    """
    try:
        return Path(os.path.realpath(path))
    except ValueError:  # a NUL byte in the name: no system call takes it; file_problem names it
        return Path(os.path.abspath(path))


def file_problem(path: Path) -> str | None:
    """What keeps ``path`` from being read as an input file, in a few words; None for a regular file.

    Said without the path, so a caller can name its field first: ``robot.urdf: a loop of symbolic links:
    /x/ur5.urdf``. A folder, a FIFO or a device is "not a regular file", not "no such file": the name is
    there, only it is no file to read (a FIFO would be read for ever).
    """
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return "no such file"
    except OSError as e:
        if e.errno == errno.ELOOP:
            return "a loop of symbolic links"
        return f"cannot read ({e.strerror})"
    except ValueError:  # a NUL byte in the name: no file can have it
        return "no such file (the name holds a NUL byte)"
    if stat.S_ISDIR(st.st_mode):
        return "not a regular file (a folder)"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    return None


def check_input_file(path: Path, where: str, limit: int = MAX_CONFIG_BYTES) -> None:
    """ConfigError ``<where>: <problem>: <path>`` unless ``path`` is a regular file of at most ``limit`` B.

    For the files a scenario names (``robot.urdf``, ``extends``, ...): ``where`` names the file and field.
    """
    problem = file_problem(path)
    if problem is None and os.stat(path).st_size > limit:
        problem = f"larger than {limit} bytes"
    if problem is not None:
        raise ConfigError(f"{where}: {problem}: {path}")


def check_file(path: Path, what: str = "file", limit: int = MAX_CONFIG_BYTES) -> None:
    """ConfigError (naming ``path``) unless it is a regular file of at most ``limit`` bytes.

    The size and type are checked before reading: ``/dev/zero`` or a FIFO would otherwise be read for ever.
    """
    problem = file_problem(path)
    if problem is not None:
        if problem.startswith("not a regular file"):
            kind = "a folder" if problem.endswith("(a folder)") else "not a regular file"
            raise ConfigError(f"{path}: {kind}, not a {what}")
        raise ConfigError(f"{path}: {problem}")
    if os.stat(path).st_size > limit:
        raise ConfigError(f"{path}: file is larger than {limit} bytes")


def read_text_file(path: Path, what: str = "file", limit: int = MAX_CONFIG_BYTES) -> str:
    """A small UTF-8 text file's content (without a byte-order mark); ConfigError (naming ``path``) else.

    The size and type are checked before reading: ``/dev/zero`` or a FIFO would otherwise be read for ever.
    """
    check_file(path, what, limit)
    try:
        with open(path, "rb") as f:
            raw = f.read(limit + 1)  # the file may grow between stat and read
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror})") from None
    if len(raw) > limit:
        raise ConfigError(f"{path}: file is larger than {limit} bytes")
    try:
        # utf-8-sig: a leading byte-order mark (Windows editors write one) is not part of the text
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start}), not a {what}") from None
    if "\x00" in text:
        raise ConfigError(f"{path}: a binary file (it holds NUL bytes), not a {what}")
    return text
