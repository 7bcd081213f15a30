"""Point the ROS 2 wheels' exported CMake include paths at this interpreter.

The ``ros-jazzy-*`` wheels were built under ``/opt/python/cpXY-cpXY``; their exported
CMake targets (``share/*/cmake/*.cmake``) name that machine's Python and numpy include
directories, which do not exist here, and CMake then refuses the imported targets
("includes non-existent path"). Rewriting them to this interpreter's include directory
and ``numpy.get_include()`` is the one fix the wheels need (see shared/ros2-on-pypi.md).
Idempotent: a second run finds nothing to change. Writes only inside the given prefix.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

_NUMPY = re.compile(r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include")
_PYINC = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")


def main(prefix: str) -> int:
    share = Path(prefix) / "share"
    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    changed = 0
    for path in share.glob("*/cmake/*.cmake"):
        text = path.read_text(encoding="utf-8")
        if "/opt/python/" not in text:
            continue
        new = _PYINC.sub(py_include, _NUMPY.sub(np_include, text))
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed += 1
    leftover = [p for p in share.glob("*/cmake/*.cmake") if "/opt/python/" in p.read_text(encoding="utf-8")]
    if leftover:
        print(f"fix_cmake_exports: unrecognised /opt/python paths remain in {leftover[:3]}", file=sys.stderr)
        return 1
    if changed:
        print(f"fix_cmake_exports: rewrote include paths in {changed} CMake export files")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else sys.prefix))
