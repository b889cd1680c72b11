"""Fault test (#14 item 5, 6): ``kill -9`` of ``lpvlane reproduce`` at several points.

After each kill no process of the run survives and the output folder is either the previous
complete run (unchanged, hash-checked) or marked incomplete; a rerun succeeds. One short
configuration (2 roads of 1 km, cheap synthesis settings) keeps it to one complete run plus two
partial ones.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hostile_helpers import snapshot
from lpvlane.errors import ConfigError
from lpvlane.outdir import LOCK_NAME, require_complete

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")]

#: Short collection; the cheapest synthesis objective and a coarse alpha_max bisection halve the
#: lpv-full design (the longest stage), which is all that this test needs of the designs.
FAST = ("workers = 2\n[collect]\nn_roads = 2\nroad_length_m = 1000.0\n"
        "[synthesis]\nobjective = \"feasibility\"\nbisection_rel_tol = 0.5\n")


def _children() -> dict[int, int]:
    """pid -> parent pid of every live process."""
    out = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    rest = fh.read().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError, IndexError):
                continue
            if rest[0] not in ("Z", "X"):
                out[int(d)] = int(rest[1])
    return out


def _descendants(root: int) -> set[int]:
    procs = _children()
    found, frontier = set(), {root}
    while frontier:
        frontier = {p for p, pp in procs.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    return set(pids) & set(_children())


def _start(out: Path, cfg: Path) -> subprocess.Popen:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "lpvlane.cli", "reproduce", "--config",
                             str(cfg), "--out", str(out)], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True, env=env)


def _kill_at(out: Path, cfg: Path, marker: str, min_children: int) -> set[int]:
    """Start a run, SIGKILL it once ``marker`` is printed and ``min_children`` processes of it
    exist; return the processes it had (all must die)."""
    proc = _start(out, cfg)
    deadline = time.time() + 300
    for line in proc.stderr:  # progress lines
        if marker in line or time.time() > deadline:
            break
    assert proc.poll() is None, "the run ended before the kill point"
    t0 = time.time()
    while len(_descendants(proc.pid)) < min_children and time.time() - t0 < 30:
        time.sleep(0.05)
    family = _descendants(proc.pid)
    assert len(family) >= min_children, family
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    t0 = time.time()
    while _alive(family) and time.time() - t0 < 10:
        time.sleep(0.05)
    assert not _alive(family), f"processes survived the kill: {_alive(family)}"
    return family


def test_kill_9_at_several_points(tmp_path):
    cfg = tmp_path / "fast.toml"
    cfg.write_text(FAST)
    out = tmp_path / "rep"

    # 1. killed while the lpv-full design runs in its worker: nothing complete, marked so
    _kill_at(out, cfg, "design lti:", min_children=1)
    with pytest.raises(ConfigError, match="no valid manifest"):
        require_complete(out)
    visible = {p.name for p in out.iterdir()}
    assert visible <= {LOCK_NAME} | {n for n in visible if n.startswith(".staging-")}
    time.sleep(1.0)  # a surviving worker would write now
    assert {p.name for p in out.iterdir()} == visible

    # 2. a rerun succeeds (and removes the killed run's staging folder)
    proc = _start(out, cfg)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-2000:]
    man = require_complete(out, command="reproduce")
    assert {"results.json", "report.html", "theta.npz", "controllers/lpv_full.json",
            "runs/lti.parquet"} <= set(man["files"])
    assert not [p for p in out.iterdir() if p.name.startswith(".staging-")]
    complete = {k: v for k, v in snapshot(out).items() if not k.startswith(".")}

    # 3. killed during the (parallel) collection: the previous complete run is untouched
    _kill_at(out, cfg, "collect ...", min_children=2)
    assert require_complete(out)  # manifest complete, every file's hash as recorded
    assert {k: v for k, v in snapshot(out).items() if not k.startswith(".")} == complete
