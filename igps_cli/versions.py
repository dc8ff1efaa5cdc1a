"""The versions of the libraries that make a run's numbers, as summary.json and a log's metadata record them.

Its own module so that a command that is no scenario run (``igps kf-test``) can record them without
importing the runner and what the runner imports; the runner re-exports both.
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata

__all__ = ["PACKAGES", "package_versions"]

PACKAGES = ("pybullet", "ompl", "toppra", "filterpy", "mcap", "mcap-ros2-support", "ur-analytic-ik", "numpy")


def package_versions() -> dict[str, str]:
    """Versions of the libraries that make the numbers, for summary.json (a fresh copy)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    # Read once per process: a sweep's every run would otherwise scan the installed distributions anew.
    out = {"python": platform.python_version()}
    for name in ("igps", *PACKAGES):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out
