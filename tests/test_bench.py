"""The benchmark scripts that hook into the stack's source still find what they hook into."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_real_time_trace_finds_every_line_it_hooks_into_and_its_copy_still_compiles(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import trace_rt
    finally:
        sys.path.remove(str(ROOT / "bench"))
    for rel, *_ in trace_rt.PATCHES:
        dest = tmp_path / trace_rt.SRC / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / trace_rt.SRC / rel, dest)
    trace_rt.patch(tmp_path)  # SystemExit, naming the line, where one is gone
    for rel, role, *_ in trace_rt.PATCHES:
        text = (tmp_path / trace_rt.SRC / rel).read_text()
        compile(text, rel, "exec")
        assert f"_dump('{role}')" in text
