"""Repair the CMake exports of the ROS 2 PyPI wheels in a virtual environment.

The wheels' exported ``share/*/cmake/*.cmake`` files name the include directories of
the machine that built them (Python headers and numpy headers under
``/opt/python/cp311-cp311``). CMake refuses to configure a package that depends on
them until those paths point at this interpreter's headers. The rewrite is idempotent:
run it after every install of ROS wheels.

Usage: python scripts/repair_ros_wheels.py [PREFIX]   (PREFIX defaults to sys.prefix)
"""

from __future__ import annotations

import pathlib
import sys
import sysconfig

import numpy

BUILDER_PYTHON_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILDER_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def repair(prefix: pathlib.Path) -> int:
    """Rewrite the builder paths in every exported CMake file under ``prefix``.

    Returns:
        The number of files changed.
    """
    replacements = {
        BUILDER_PYTHON_INCLUDE: sysconfig.get_paths()["include"],
        BUILDER_NUMPY_INCLUDE: numpy.get_include(),
    }
    changed = 0
    for cmake_file in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = cmake_file.read_text()
        repaired = text
        for old, new in replacements.items():
            repaired = repaired.replace(old, new)
        if repaired != text:
            cmake_file.write_text(repaired)
            changed += 1
    return changed


def main() -> None:
    prefix = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else sys.prefix)
    changed = repair(prefix)
    print(f"repair_ros_wheels: {changed} CMake export file(s) repaired under {prefix}")


if __name__ == "__main__":
    main()
