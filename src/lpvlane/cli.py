"""Command-line interface: ``lpvlane <command>``; each stage reads and writes plain artefacts.

Handlers are imported lazily so that ``lpvlane --help`` is fast and a broken optional stage
cannot break the others.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, TextIO

from lpvlane.errors import LpvlaneError

if TYPE_CHECKING:  # pragma: no cover
    from lpvlane.experiments.common import Progress

#: command -> (module, function, help). The function takes the parsed namespace, returns an int.
HANDLERS: dict[str, tuple[str, str, str]] = {
    "collect": ("lpvlane.experiments.collect", "cli_collect",
                "collect scheduling trajectories theta(t) on highway roads"),
    "reduce": ("lpvlane.experiments.reduce", "cli_reduce",
               "PCA reduction of theta and polytope construction"),
    "design": ("lpvlane.experiments.design", "cli_design",
               "LMI synthesis of a controller (lti, lpv-full, lpv-reduced, robust designs, baselines)"),
    "verify": ("lpvlane.synthesis.export", "cli_verify",
               "re-verify a controller.json in numpy from the physics alone"),
    "simulate": ("lpvlane.experiments.simulate", "cli_simulate",
                 "closed-loop simulation of a controller.json on a road"),
    "reproduce": ("lpvlane.cli", "cmd_reproduce",
                  "the paper's experiment end to end, with report"),
    "campaign": ("lpvlane.experiments.campaign", "cli_campaign",
                 "sensitivity of the LTI-vs-LPV comparison to the common synthesis settings"),
    "validate-plant": ("lpvlane.plant.validation", "cli_validate_plant",
                       "check the full-vehicle plant against CommonRoad's MB model "
                       "(needs the extra lpvlane[validation])"),
    "plot": ("lpvlane.experiments.plot", "cli_plot",
             "plot one or more runs (e_y, heading, steering, speed, roll, scheduling)"),
    "report": ("lpvlane.cli", "cmd_report",
               "rebuild report.html of a reproduce folder (with campaign.json and a suite)"),
    "config": ("lpvlane.experiments.config", "cli_config",
               "check a config file and print the effective settings (or the key reference)"),
    "evaluate": ("lpvlane.cli", "cmd_evaluate",
                 "run a scenario suite (file or built-in name) on Dask into a Parquet dataset "
                 "with summary.json and report.html"),
    "presets": ("lpvlane.experiments.suite", "cli_presets",
                "list road kinds, vehicles, tyres and built-in suites with their parameters"),
}

#: Optional packages of a command: (import name, extra that installs it).
EXTRAS: dict[str, tuple[str, str]] = {"validate-plant": ("vehiclemodels", "validation")}

#: Commands that may run for minutes: a heartbeat on stderr while they are silent.
LONG_COMMANDS: tuple[str, ...] = ("collect", "design", "reproduce", "campaign", "validate-plant",
                                  "evaluate")

class _FMT(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` shows each option's default, except the uninformative ones (off flags, None)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default in (None, False) or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def _m_arg(text: str) -> int | str:
    """``--m``: an integer 1..5 or ``auto`` (argparse type)."""
    if text == "auto":
        return text
    if text.isdigit() and 1 <= int(text) <= 5:
        return int(text)
    raise argparse.ArgumentTypeError(f"{text!r}: allowed an integer 1..5 or 'auto'")


def build_parser() -> argparse.ArgumentParser:
    """The ``lpvlane`` parser: one subcommand per entry of :data:`HANDLERS`."""
    parser = argparse.ArgumentParser(
        prog="lpvlane", formatter_class=_FMT,
        description="Robust LPV lane keeping with PCA-based scheduling-variable reduction. "
                    "Pipeline: collect -> reduce -> design -> simulate -> plot; reproduce runs "
                    "it all and writes report.html. Settings: one TOML schema for every "
                    "--config (docs/config.md, `lpvlane config --markdown`).",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    def add(name: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=HANDLERS[name][2], description=HANDLERS[name][2],
                              formatter_class=_FMT)

    p = add("collect")
    p.add_argument("--out", default="theta.npz", help="output file (.npz)")
    p.add_argument("--seed", type=int, default=0, help="random seed (deterministic runs)")
    p.add_argument("--rate-hz", type=float, default=10.0, help="sampling rate of theta [Hz]")
    p.add_argument("--n-roads", type=int, default=None,
                   help="number of highway roads (None: 6, or 2 with --quick)")
    p.add_argument("--quick", action="store_true", help="short collection (tests)")
    p.add_argument("--vehicle", default="bmw_320i", help="vehicle preset name or TOML path")
    p.add_argument("--no-progress", action="store_true", help="no progress display")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")

    p = add("reduce")
    p.add_argument("theta", help="theta.npz from `lpvlane collect`")
    p.add_argument("--out", default="reduction.json", help="output file (.json)")
    p.add_argument("--m", type=_m_arg, default=3, metavar="{1..5,auto}",
                   help="reduced dimension m, an integer in [1, l] with l = 5, or 'auto': the "
                        "smallest m whose residual-aware design is certified (table in "
                        "<out>_m_auto.json)")
    p.add_argument("--v-threshold", type=float, default=None,
                   help="choose the smallest m with v_m >= this instead of --m")
    p.add_argument("--polytope", default="tight-simplex",
                   choices=["tight-simplex", "corner-simplex", "box"], help="polytope type")
    p.add_argument("--normalization", default="minmax", choices=["minmax", "zscore"],
                   help="normalisation of theta before the PCA")
    p.add_argument("--figures", default=None, help="folder for the reduction figures")

    p = add("design")
    p.add_argument("reduction", help="reduction.json from `lpvlane reduce`")
    p.add_argument("--out", default="controller.json", help="output controller file (.json)")
    from lpvlane.synthesis.design import DESIGN_KINDS  # the one list of design names

    p.add_argument("--design", default="lpv-reduced", choices=list(DESIGN_KINDS))
    p.add_argument("--theta", default=None, help="theta.npz for the gamma check (default: "
                   "the data file named in reduction.json)")
    p.add_argument("--config", default=None,
                   help="TOML config (vehicle, [synthesis], [design]; docs/config.md)")

    p = add("verify")
    p.add_argument("controller", help="controller.json to re-verify")

    p = add("simulate")
    p.add_argument("controller", help="controller.json from `lpvlane design`")
    p.add_argument("--road", default="interchange", help="road preset (interchange, highway)")
    p.add_argument("--out", default="run.parquet", help="time series output (.parquet or .csv)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--figures", default=None, metavar="PNG",
                   help="also plot the run into this image (as `lpvlane plot`)")
    p.add_argument("--no-speed-control", action="store_true",
                   help="hold the cruise speed instead of the roll-limited speed profile")
    p.add_argument("--allow-vehicle-mismatch", action="store_true",
                   help="run a controller designed for other vehicle numbers (robustness tests)")
    p.add_argument("--config", default=None,
                   help="TOML config (vehicle, cruise_speed_kph, [loop]; docs/config.md)")

    p = add("reproduce")
    p.add_argument("--out", default="out/reproduce", help="output folder")
    p.add_argument("--quick", action="store_true", help="shorter data collection (tests)")
    p.add_argument("--config", default=None,
                   help="TOML config overriding the defaults (docs/config.md)")
    p.add_argument("--no-progress", action="store_true", help="no progress display")
    p.add_argument("--suite", default=None, metavar="DIR",
                   help="output folder of `lpvlane evaluate` to link in the report")

    p = add("campaign")
    p.add_argument("reproduce_dir", help="output folder of `lpvlane reproduce`")
    p.add_argument("--out", default=None, help="campaign.json (default: in reproduce_dir)")
    p.add_argument("--config", default=None, help="TOML config (docs/config.md)")

    p = add("validate-plant")
    p.add_argument("--json", default=None, help="write the result table as JSON here")
    p.add_argument("--quick", action="store_true", help="shortened manoeuvres (tests)")

    p = add("plot")
    p.add_argument("runs", nargs="+", metavar="RUN",
                   help="run files (.parquet or .csv from simulate, or runs/*.parquet)")
    p.add_argument("--out", default="runs.png", help="output image (.png, .svg or .pdf)")
    p.add_argument("--x", default="s", choices=["s", "t"],
                   help="abscissa: arc length s [m] or time t [s]")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")

    p = add("evaluate")
    p.add_argument("suite", help="suite TOML file or built-in suite name (`lpvlane presets`)")
    p.add_argument("--out", required=True, help="output folder (resumable; locked while running)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: one per CPU)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="existing Dask scheduler, e.g. tcp://host:8786 (instead of a "
                        "LocalCluster)")
    p.add_argument("--save-runs", action="store_true",
                   help="also keep every run's time series in OUT/runs/")
    p.add_argument("--force", action="store_true", help="rerun runs whose rows exist")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    add("presets")

    p = add("report")
    p.add_argument("reproduce_dir", help="output folder of `lpvlane reproduce`")
    p.add_argument("--suite", default=None, metavar="DIR",
                   help="output folder of `lpvlane evaluate` to link (default: DIR/suite)")

    p = add("config")
    p.add_argument("--config", default=None, help="TOML file to check (default: the defaults)")
    p.add_argument("--markdown", action="store_true",
                   help="print the key-by-key reference (docs/config.md) instead")
    p.add_argument("--update-doc", default=None, metavar="MD",
                   help="rewrite the generated reference of this file (docs/config.md) after "
                        "its '## Reference' heading")
    return parser


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run the experiment (experiments layer), then build the report from its artefacts."""
    from pathlib import Path

    from lpvlane.experiments.config import load_settings, paper_settings, quick
    from lpvlane.experiments.reproduce import reproduce
    from lpvlane.report.build import build_report, draw_figures

    st = load_settings(args.config, base=paper_settings())
    if args.quick:
        st = quick(st)
    prog = _HeartbeatProgress(not args.no_progress)
    try:
        # The report is built in the run's staging folder, before it is swapped in.
        suite = getattr(args, "suite", None)
        # The figures are drawn while the last (robust) designs run, the page at the end.
        drawn: dict[str, str] = {}
        results = reproduce(st, args.out, prog,
                            finish=lambda d: build_report(d, suite_dir=suite,
                                                          final_dir=args.out,
                                                          figures=drawn or None),
                            early=lambda d, sd, parts: drawn.update(draw_figures(d, sd, parts)))
        page = Path(args.out) / "report.html"
    finally:
        prog.close()
    comp = results["comparison"]
    print(f"results: {Path(args.out) / 'results.json'}; report: {page}")
    if args.quick:
        print("note: --quick run (2 short highway roads): not the paper's experiment")
    from lpvlane.experiments.plot import polytope_warning

    warns = {name: polytope_warning(name, m) for name, m in results.get("runs", {}).items()}
    outside = [name for name, w in warns.items() if w]
    if "ey_rms_reduction_pct" in comp:
        print(f"LPV-reduced vs LTI: RMS e_y reduction {comp['ey_rms_reduction_pct']:.1f} %, "
              f"max |e_y| reduction {comp['ey_max_reduction_pct']:.1f} % (paper: about 30 %)"
              + (f"; NOT covered by the certificates: the scheduling left the polytope in "
                 f"{', '.join(outside)}" if outside else ""))
    for w in warns.values():
        if w:
            print(f"warning: {w}", file=sys.stderr)
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Handler of ``lpvlane evaluate``: the suite run (experiments layer) with the suite report
    writer (report layer) handed to it."""
    from pathlib import Path

    from lpvlane.experiments.suite_run import evaluate
    from lpvlane.experiments.suite_summary import format_summary
    from lpvlane.report.suite_report import write_suite_report

    summary = evaluate(args.suite, args.out, workers=args.workers, scheduler=args.scheduler,
                       save_runs=args.save_runs, force=args.force,
                       progress=not getattr(args, "no_progress", False),
                       report=write_suite_report)
    print(format_summary(summary))
    print(f"wrote {Path(args.out) / 'rows'} ({summary['rows']} rows), "
          f"{Path(args.out) / 'summary.json'}, {Path(args.out) / 'report.html'}")
    return 1 if summary.get("task_failures") else 0


def cmd_report(args: argparse.Namespace) -> int:
    """Rebuild figures and report.html from a reproduce folder's artefacts."""
    from lpvlane.outdir import amend
    from lpvlane.report.build import build_report

    # a complete run only; the manifest records the redrawn files (lpvlane.outdir)
    with amend(args.reproduce_dir, command="reproduce"):
        page = build_report(args.reproduce_dir, suite_dir=args.suite)
    print(f"wrote {page}")
    return 0


class _Heartbeat:
    """Prints ``still working`` on stderr after every ``period_s`` of silence (daemon thread)."""

    def __init__(self, label: str, period_s: float = 15.0, enabled: bool = True,
                 stream: TextIO | None = None) -> None:
        import threading
        import time

        self.label = label
        self.period_s = period_s
        self.stream = stream or sys.stderr
        self._time = time
        self.t0 = self._last = time.perf_counter()
        self._stop = threading.Event()
        self._thread = None
        if enabled:
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()

    def touch(self, label: str | None = None) -> None:
        """Something was printed: restart the silence clock (and name the current step)."""
        self._last = self._time.perf_counter()
        if label:
            self.label = label

    def _run(self) -> None:
        while not self._stop.wait(1.0):
            now = self._time.perf_counter()
            if now - self._last >= self.period_s:
                print(f"[{now - self.t0:7.1f} s] still working: {self.label}", file=self.stream,
                      flush=True)
                self._last = now

    def close(self) -> None:
        """Stop the thread (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)


def _HeartbeatProgress(enabled: bool) -> "Progress":
    """A :class:`lpvlane.experiments.common.Progress` that is never silent for a minute."""
    from lpvlane.experiments.common import Progress

    class HeartbeatProgress(Progress):
        def __init__(self) -> None:
            super().__init__(enabled)
            self.heartbeat = _Heartbeat("reproduce", enabled=enabled, stream=self.stream)

        def say(self, text: str) -> None:
            self.heartbeat.touch(f"reproduce, last step: {' '.join(text.split())[:70]}")
            super().say(text)

        def close(self) -> None:
            self.heartbeat.close()

    return HeartbeatProgress()


def _check_extras(command: str) -> None:
    """One line naming the extra when a command's optional dependency is missing."""
    from importlib.util import find_spec

    from lpvlane.errors import ConfigError

    if command in EXTRAS:
        module, extra = EXTRAS[command]
        if find_spec(module) is None:
            raise ConfigError(f"{command} needs the optional package {module!r}: "
                              f"pip install 'lpvlane[{extra}]'")


def _check_overwrite(args: argparse.Namespace) -> None:
    """``simulate`` and ``plot`` never replace an existing output silently (--force does)."""
    from pathlib import Path

    from lpvlane.errors import ConfigError

    out = getattr(args, "out", None)
    if args.command in ("simulate", "plot") and out and not getattr(args, "force", False):
        if Path(out).exists():
            raise ConfigError(f"--out {out} exists; use --force to overwrite it or choose "
                              f"another name")


def _check_input_type(args: argparse.Namespace) -> None:
    """A wrong file type names what the file is, not a loader's internals."""
    from pathlib import Path

    from lpvlane.errors import ConfigError

    if args.command != "reduce":
        return
    p = Path(args.theta)
    if not p.is_file():
        raise ConfigError(f"theta file not found: {p}" if not p.exists()
                          else f"{p} is a directory, not a theta.npz file")
    with p.open("rb") as fh:
        head = fh.read(8)
    if not head.startswith(b"PK"):
        kind = ("JSON/text" if head[:1] in (b"{", b"[") or head.isascii() else "binary data")
        raise ConfigError(f"{p} is not a NumPy .npz archive (it looks like {kind}); "
                          f"reduce needs the theta.npz written by `lpvlane collect`")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lpvlane`` command; returns the exit code (2: bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from importlib.metadata import version

        print(f"lpvlane {version('lpvlane')}")
        return 0
    if not args.command:
        parser.print_help()
        return 0
    module, func, _ = HANDLERS[args.command]
    beat = None
    try:
        _check_extras(args.command)
        _check_overwrite(args)
        _check_input_type(args)
        _check_outputs(args)
        if getattr(args, "config", None) is not None:
            # One schema for every command: a bad file fails here, before any work.
            from lpvlane.experiments.config import load_settings

            load_settings(args.config)
        handler = getattr(importlib.import_module(module), func)
        if args.command in LONG_COMMANDS and args.command != "reproduce":
            # reproduce has its own progress; the others speak on a terminal when silent
            beat = _Heartbeat(args.command, enabled=sys.stderr.isatty()
                              and not getattr(args, "no_progress", False))
        status = int(handler(args) or 0)
        if args.command == "campaign" and status == 0:
            _refresh_report(args.reproduce_dir)
        return status
    except LpvlaneError as exc:
        # Our own errors carry a diagnosis; show it without a traceback.
        print(f"lpvlane {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        # A file the command touches: name it (no traceback).
        where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        print(f"lpvlane {args.command}: error: {where or 'I/O'}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # noqa: BLE001 - last resort: one line naming the problem
        if os.environ.get("LPVLANE_TRACEBACK"):
            raise
        print(f"lpvlane {args.command}: internal error: {type(exc).__name__}: "
              f"{_one_line(exc)} (set LPVLANE_TRACEBACK=1 for the traceback; please report "
              "it)", file=sys.stderr)
        return 70
    finally:
        if beat is not None:
            beat.close()


def _refresh_report(reproduce_dir: str) -> None:
    """After ``campaign``: rebuild the folder's report so the campaign table appears in it."""
    from pathlib import Path

    if (Path(reproduce_dir) / "report.html").exists():
        from lpvlane.outdir import amend
        from lpvlane.report.build import build_report

        with amend(reproduce_dir, command="reproduce"):  # manifest records the new files
            page = build_report(reproduce_dir)
        print(f"updated {page} (campaign table)")


#: command -> (argument, allowed suffixes or "folder") of its outputs, checked before any work.
OUTPUTS: dict[str, tuple[tuple[str, tuple[str, ...] | str], ...]] = {
    "collect": (("out", (".npz",)),),
    "reduce": (("out", (".json",)), ("figures", "folder")),
    "design": (("out", (".json",)),),
    "simulate": (("out", (".parquet", ".csv")), ("figures", (".png", ".svg", ".pdf"))),
    "reproduce": (("out", "folder"),),
    "campaign": (("out", (".json",)),),
    "validate-plant": (("json", (".json",)),),
    "plot": (("out", (".png", ".svg", ".pdf")),),
    "evaluate": (("out", "folder"),),
}


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path is writable and of the right kind before any computation (one line)."""
    from lpvlane.outdir import check_output_file, check_output_folder

    for attr, kind in OUTPUTS.get(args.command, ()):
        value = getattr(args, attr, None)
        if value is None:
            continue
        if kind == "folder":
            check_output_folder(value, what=f"--{attr}")
        else:
            check_output_file(value, kind, what=f"--{attr}")


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
