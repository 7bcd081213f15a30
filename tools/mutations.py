"""Mutation check of the law: each mutation of core/laws.py must fail a test without golden bags.

Copies the package, applies one mutation at a time (the four a review found the suite
blind to), and runs the law tests that read no golden bag against the copy
(``$SCCDC_SOURCE``). Exit 0 when every mutation is caught.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ros2_ws" / "src" / "sccdc_controller"
TESTS = ["tests/test_law_reference.py", "tests/test_laws.py"]

MUTATIONS = {
    "the coupling term's sign flipped": ('named["coupling"] = g.neg(coupling)', 'named["coupling"] = coupling'),
    "the observer damping divided by D instead of 2D": (
        "g.neg(g.div(g.mul(g.mul(bi, g.sum(damping)), zi), two_D))",
        "g.neg(g.div(g.mul(g.mul(bi, g.sum(damping)), zi), D[-1]))"),
    "the observer part of alpha_dot (eq. 15) dropped": (
        "parts.append(g.mul(dq, qdot[name]))", "pass"),
    "the own BLF damping term dropped": (
        'named["BLF damping"] = g.neg(g.div(g.mul(g.mul(bi, own), zi), two_D))', "pass"),
}


def main() -> int:
    argparse.ArgumentParser(description=__doc__.split("\n")[0]).parse_args()
    missed = []
    for label, (old, new) in MUTATIONS.items():
        with tempfile.TemporaryDirectory() as tmp:
            copy = Path(tmp) / "src"
            shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
            laws = copy / "sccdc_controller" / "core" / "laws.py"
            text = laws.read_text()
            if text.count(old) != 1:
                print(f"cannot apply: {label}", file=sys.stderr)
                return 3
            laws.write_text(text.replace(old, new))
            env = dict(os.environ, SCCDC_SOURCE=str(copy), SCCDC_CACHE_DIR=str(Path(tmp) / "cache"))
            cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *TESTS]
            proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False)  # noqa: S603
            failed = [line.split(" ")[1] for line in proc.stdout.splitlines() if line.startswith("FAILED")]
            print(f"{label}: {len(failed)} tests fail" + (f" ({', '.join(f.split('::')[1][:60] for f in failed[:3])}, "
                                                          "...)" if failed else " - NOT CAUGHT"))
            if not failed:
                missed.append(label)
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
