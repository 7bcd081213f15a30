"""The shared-memory files of Fast DDS that a killed process leaves in ``/dev/shm``.

On one host rmw_fastrtps runs the stack over shared memory (README, "Transports"). A
participant's ports and segments are files in ``/dev/shm``, each with a lock file held
while its process lives; a process killed by a signal never removes them. They are RAM
(tmpfs), and later participants were seen to hang at creation beside them. eProsima's
remedy is ``fastdds shm clean``, which ships with the wheels: it removes the files whose
lock nobody holds, so the live participants of other runs keep theirs. This module runs
that tool after a run had to kill a process, and for the test suite at its end.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

#: the wheels' ``fastdds`` tool (``bin/fastdds`` calls it with whatever ``python3`` is first on PATH)
TOOL = Path(sys.prefix) / "tools" / "fastdds" / "fastdds.py"


def clean_zombies(timeout_s: float = 30.0) -> str:
    """Run ``fastdds shm clean``; one line saying what it removed, or why it could not.

    Never raises: it runs while a run stops, whose own result must not be lost to it.
    """
    if not TOOL.is_file():
        return f"fastdds shm clean not run: {TOOL} missing (run bin/bootstrap)"
    # the tool imports its sub-commands from its own folder, which PYTHONSAFEPATH (bin/env.sh)
    # takes off sys.path: "No module named 'discovery'"; that folder is the install's, not the user's
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    try:
        proc = subprocess.run([sys.executable, str(TOOL), "shm", "clean"], capture_output=True, text=True,  # noqa: S603
                              timeout=timeout_s, check=False, env=env)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"fastdds shm clean failed: {exc}"
    if proc.returncode != 0:
        said = (proc.stderr.strip() or proc.stdout.strip()).splitlines()
        return f"fastdds shm clean exited {proc.returncode}: {said[-1] if said else 'no output'}"
    cleaned = [line.strip() for line in proc.stdout.splitlines() if "zombie" in line]
    return "fastdds shm clean: " + ", ".join(cleaned) if cleaned else "fastdds shm clean: nothing to remove"
