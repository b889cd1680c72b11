"""Helpers of the hostile-input tests: run the CLI in-process and check what it left behind."""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

from lpvlane.cli import main


def snapshot(root: Path) -> dict[str, tuple[str, int]]:
    """relative path -> (sha256, mtime_ns) of every file and folder under ``root``."""
    out = {}
    for p in sorted(root.rglob("*")):
        key = p.relative_to(root).as_posix()
        if p.is_file():
            out[key] = (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
        else:
            out[key] = ("dir", 0)
    return out


def cli_fails(argv: list[str], capsys, root: Path, *needles: str, rc: int = 2) -> str:
    """Run ``lpvlane argv`` in-process; assert the exit code, ONE stderr line (no traceback)
    containing every needle, and that nothing under ``root`` was written or changed."""
    before = snapshot(root)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(argv)
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert code == rc, (code, cap.err, cap.out)
    assert "Traceback" not in cap.err + cap.out
    assert len(lines) == 1, cap.err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert snapshot(root) == before, "output written or changed"
    return lines[0]


def edit_json(path: Path, change) -> Path:
    """Apply ``change(dict) -> dict | str`` to a JSON file (a str result is written as is)."""
    data = json.loads(path.read_text())
    new = change(data)
    path.write_text(new if isinstance(new, str) else json.dumps(new))
    return path
