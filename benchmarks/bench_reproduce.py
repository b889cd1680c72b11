"""Wall time of ``lpvlane reproduce`` by stage, warm (numba cache filled) and optionally cold.

Usage: ``python benchmarks/bench_reproduce.py [--cold] [--quick] [--keep DIR]``. Runs the
installed ``lpvlane reproduce`` in a subprocess into a temporary folder (twice with ``--cold``:
first with an empty ``NUMBA_CACHE_DIR``, i.e. every kernel compiled, then warm from that
cache), and prints the stages from ``results.json`` (``timings``), each design's wall and CPU
seconds (the designs of ``WORKER_DESIGNS`` run in worker processes, in parallel with the main
process), the CPU seconds of the whole process tree (load-independent), the report stage
(command wall minus ``total_s``) and, as the reference of the same
run, the wall time of one interchange simulation (the ``lti`` run): the ratio
reproduce / one simulation is what stays comparable across machines. Targets (issue #13):
warm <= 20 s, cold <= 35 s on the 2-core machine. Writes nothing outside the temp folder.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run_once(out: Path, quick: bool, env: dict) -> dict:
    lp = Path(sys.executable).with_name("lpvlane")
    cmd = [str(lp), "reproduce", "--out", str(out), "--no-progress"] + (["--quick"] if quick
                                                                          else [])
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"reproduce failed ({proc.returncode}): {proc.stderr.strip()[-400:]}")
    r = json.loads((out / "results.json").read_text())
    r["_wall_s"] = wall
    # CPU of the whole process tree (reproduce and its workers): load-independent, unlike wall
    r["_cpu_s"] = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    r["_load"] = os.getloadavg()[0]
    return r


def show(label: str, r: dict) -> None:
    t = r["timings"]
    wall = r["_wall_s"]
    ref = r["runs"]["lti"]["wall_s"]
    print(f"{label}: {wall:.1f} s wall in all (target {'35' if 'cold' in label else '20'} s); "
          f"one interchange simulation {ref:.2f} s -> ratio {wall / ref:.0f}x")
    print(f"  CPU of the process tree {r['_cpu_s']:.1f} s (on 2 cores >= {r['_cpu_s'] / 2:.1f} s "
          f"wall); load average at the end {r['_load']:.1f}")
    rows = [("collect", t["collect_s"]), ("reduce", t["reduce_s"]),
            ("designs (main process, incl. waiting)", t["design_s"]),
            ("simulations", t["simulate_s"]), ("results.json total", t["total_s"]),
            ("report + process start/exit", wall - t["total_s"])]
    for name, v in rows:
        print(f"  {name:38s} {v:6.2f} s")
    print(f"  {'design':22s} {'wall [s]':>9s} {'CPU [s]':>8s}  LMIs")
    for name, s in r["synthesis"].items():
        cpu = s.get("cpu_s")
        print(f"  {name:22s} {s.get('wall_s', float('nan')):9.2f} "
              f"{cpu if cpu is not None else float('nan'):8.2f}  {s.get('lmi_count')}")
    c = r["comparison"]
    print(f"  headline: RMS e_y reduction {c['ey_rms_reduction_pct']:.1f} %, "
          f"max {c['ey_max_reduction_pct']:.1f} %")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cold", action="store_true", help="first run with an empty numba cache")
    ap.add_argument("--quick", action="store_true", help="reproduce --quick")
    ap.add_argument("--keep", help="folder to keep the output in (default: a temp folder)")
    args = ap.parse_args()
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_reproduce_"))
    env = dict(os.environ)
    if args.cold:
        env["NUMBA_CACHE_DIR"] = str(base / "numba_cache")
        show("cold (empty numba cache)", run_once(base / "cold", args.quick, env))
    show("warm", run_once(base / "warm", args.quick, env))
    print(f"load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
