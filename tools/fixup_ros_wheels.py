#!/usr/bin/env python3
"""Rewrite the include paths that the ROS 2 Jazzy PyPI wheels hard-code.

The wheels are built in a manylinux container, so their exported CMake
targets (``share/*/cmake/*.cmake``) point at
``/opt/python/cp311-cp311/include/python3.11`` and at numpy's headers inside
that container.  colcon-building an interface package (bbh_msgs) against them
fails until both are rewritten to this interpreter's include directory and to
``numpy.get_include()``.  See ../shared/ENVIRONMENT.md.

Idempotent: a file that no longer contains the container paths is left alone.
Usage: fixup_ros_wheels.py PREFIX   (PREFIX = the virtualenv root)
"""
import pathlib
import re
import sys
import sysconfig

import numpy

CONTAINER_PY_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
CONTAINER_NUMPY_INCLUDE = re.compile(
    r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include")


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: fixup_ros_wheels.py PREFIX", file=sys.stderr)
        return 2
    prefix = pathlib.Path(argv[1])
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    changed = 0
    for path in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = path.read_text()
        new = CONTAINER_NUMPY_INCLUDE.sub(np_include, text)
        new = CONTAINER_PY_INCLUDE.sub(py_include, new)
        if new != text:
            path.write_text(new)
            changed += 1
    print(f"fixup: rewrote {changed} CMake file(s) to {py_include} and {np_include}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
