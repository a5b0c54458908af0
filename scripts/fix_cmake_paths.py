"""Rewrite the ROS wheels' CMake export files to this machine's Python and numpy paths.

The PyPI ROS 2 wheels were built in a manylinux container; their
``share/*/cmake/*.cmake`` files name ``/opt/python/cp311-cp311/...``.  colcon builds of
interface packages need the local include directories instead (ARCHITECTURE.md,
"Environment facts").  Idempotent: prints how many files it changed.
"""

from __future__ import annotations

import pathlib
import sys
import sysconfig

import numpy

BUILD_PY_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILD_NP_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    replacements = {
        BUILD_NP_INCLUDE: numpy.get_include(),
        BUILD_PY_INCLUDE: sysconfig.get_paths()["include"],
    }
    changed = 0
    for path in sorted((prefix / "share").glob("*/cmake/*.cmake")):
        text = path.read_text(errors="surrogateescape")
        new = text
        for old, repl in replacements.items():
            new = new.replace(old, repl)
        if new != text:
            path.write_text(new, errors="surrogateescape")
            changed += 1
    print(f"fix_cmake_paths: rewrote {changed} CMake export file(s) under {prefix / 'share'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
