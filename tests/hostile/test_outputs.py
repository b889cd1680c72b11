"""Output paths (#14 items 4, 5, 6, 8): checked before any computation, one run per folder,
crash-safe swap-in with a manifest every reader checks, workers that die with their parent."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from hostile_helpers import cli_fails
from lpvlane.errors import ConfigError, OutputError
from lpvlane.outdir import (MANIFEST_NAME, OutputFolder, check_output_file, clean_stale_tmp,
                            read_manifest, require_complete)


def _read_only_folder(tmp_path: Path) -> Path:
    """A folder nobody can write into: chmod for a normal user; root ignores modes, so use
    /sys (read-only for everyone, also root)."""
    if os.geteuid() != 0:
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o555)
        return d
    if not os.path.isdir("/sys/kernel"):
        pytest.skip("no /sys on this system")  # pragma: no cover
    return Path("/sys/kernel")


@pytest.mark.parametrize("command", ["design", "simulate", "collect", "reproduce"])
def test_read_only_output_fails_first(work, capsys, command):
    ro = _read_only_folder(work)
    argv = {"design": ["design", str(work / "reduction.json"), "--out", str(ro / "c.json")],
            "simulate": ["simulate", str(work / "lti.json"), "--out", str(ro / "r.parquet")],
            "collect": ["collect", "--out", str(ro / "theta.npz")],
            "reproduce": ["reproduce", "--out", str(ro / "rep")]}[command]
    t0 = time.perf_counter()
    cli_fails(argv, capsys, work, str(ro), "cannot write into folder")
    assert time.perf_counter() - t0 < 5.0  # before any computation


def test_directory_where_a_file_is_expected(work, capsys):
    (work / "out.json").mkdir()
    cli_fails(["design", str(work / "reduction.json"), "--out", str(work / "out.json")],
              capsys, work, "out.json", "is a directory")
    (work / "run.parquet").mkdir()
    cli_fails(["simulate", str(work / "lti.json"), "--out", str(work / "run.parquet"), "--force"],
              capsys, work, "run.parquet", "is a directory")
    (work / "t.npz").mkdir()
    cli_fails(["collect", "--out", str(work / "t.npz")], capsys, work, "t.npz", "is a directory")


def test_existing_file_where_a_folder_is_expected(work, capsys):
    cli_fails(["reproduce", "--out", str(work / "lti.json")], capsys, work, "lti.json",
              "is an existing file")
    cli_fails(["reproduce", "--out", str(work / "lti.json" / "sub")], capsys, work,
              "lti.json", "is a file, not a folder")
    cli_fails(["design", str(work / "reduction.json"), "--out",
               str(work / "lti.json" / "c.json")], capsys, work, "is a file, not a folder")


def test_second_run_into_a_locked_folder_fails_at_once(tmp_path, capsys):
    out = tmp_path / "rep"
    with OutputFolder(out, "reproduce"):
        t0 = time.perf_counter()
        cli_fails(["reproduce", "--quick", "--out", str(out)], capsys, tmp_path,
                  "another lpvlane run", f"pid {os.getpid()}")
        assert time.perf_counter() - t0 < 5.0
        with pytest.raises(OutputError, match="another lpvlane run"):
            OutputFolder(out, "evaluate").__enter__()
    with OutputFolder(out, "reproduce"):  # released at exit
        pass


def test_commit_manifest_and_readers(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(ConfigError, match="not a folder"):
        require_complete(out)
    with OutputFolder(out, "reproduce", inputs={"settings": "abc"}) as run:
        (run.staging / "sub").mkdir()
        (run.staging / "sub" / "a.txt").write_text("first")
        (run.staging / "b.txt").write_text("b")
        with pytest.raises(ConfigError, match="no valid manifest"):
            require_complete(out)  # nothing complete yet: the staged run is invisible
        man = run.commit()
    assert man["complete"] and set(man["files"]) == {"sub/a.txt", "b.txt"}
    assert require_complete(out, inputs={"settings": "abc"}, command="reproduce")["complete"]
    with pytest.raises(ConfigError, match="stale run: input 'settings'"):
        require_complete(out, inputs={"settings": "xyz"})
    with pytest.raises(ConfigError, match="made by `lpvlane reproduce`"):
        require_complete(out, command="evaluate")
    (out / "sub" / "a.txt").write_text("tampered")
    with pytest.raises(ConfigError, match="a.txt: changed after the run"):
        require_complete(out)
    # a second run replaces the first one entirely (b.txt is not part of it any more)
    (out / "mine.txt").write_text("a user's own file")
    with OutputFolder(out, "reproduce") as run:
        (run.staging / "sub").mkdir()
        (run.staging / "sub" / "c.txt").write_text("second")
        run.commit()
    assert sorted(require_complete(out)["files"]) == ["sub/c.txt"]
    assert not (out / "b.txt").exists() and not (out / "sub" / "a.txt").exists()
    assert (out / "mine.txt").read_text() == "a user's own file"
    assert not [p for p in out.iterdir() if p.name.startswith((".staging", ".trash"))]


def test_failed_run_leaves_the_old_one(tmp_path):
    out = tmp_path / "run"
    with OutputFolder(out, "reproduce") as run:
        (run.staging / "r.txt").write_text("old")
        run.commit()
    with pytest.raises(RuntimeError):
        with OutputFolder(out, "reproduce") as run:
            (run.staging / "r.txt").write_text("new, half done")
            raise RuntimeError("killed")
    assert (out / "r.txt").read_text() == "old" and require_complete(out)


def test_crash_during_the_swap_marks_the_folder_incomplete(tmp_path, monkeypatch):
    out = tmp_path / "run"
    with OutputFolder(out, "reproduce") as run:
        (run.staging / "a.txt").write_text("old")
        run.commit()
    real = os.replace
    calls = {"n": 0}

    def dying_replace(src, dst):
        calls["n"] += 1
        if calls["n"] == 3:  # manifest (1), first entry (2), then the crash
            raise OSError(28, "No space left on device", str(dst))
        return real(src, dst)

    with OutputFolder(out, "reproduce") as run:
        for name in ("a.txt", "b.txt"):
            (run.staging / name).write_text("new")
        monkeypatch.setattr(os, "replace", dying_replace)
        with pytest.raises(OSError):
            run.commit()
        monkeypatch.setattr(os, "replace", real)
    man = read_manifest(out)
    assert man["complete"] is False and man["stage"] == "swap"
    with pytest.raises(ConfigError, match="incomplete run"):
        require_complete(out)
    with OutputFolder(out, "reproduce") as run:  # a rerun succeeds
        (run.staging / "a.txt").write_text("rerun")
        run.commit()
    assert require_complete(out) and (out / "a.txt").read_text() == "rerun"


def test_stale_tmp_files_are_cleaned(tmp_path):
    from lpvlane.atomic import atomic_write_text

    (tmp_path / "sub").mkdir()
    for p in (tmp_path / ".results.json.k3j2.tmp", tmp_path / "sub" / ".x.parquet.abc.tmp"):
        p.write_text("half")
    (tmp_path / ".staging-999999").mkdir()
    (tmp_path / "keep.tmp").write_text("not ours (no leading dot)")
    assert clean_stale_tmp(tmp_path) == 3
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["keep.tmp", "sub"]
    atomic_write_text(tmp_path / "a.txt", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "keep.tmp", "sub"]


def test_check_output_file_creates_nothing(tmp_path):
    target = tmp_path / "new" / "deeper" / "c.json"
    assert check_output_file(target, (".json",)) == target
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(OutputError, match="suffix must be .json"):
        check_output_file(tmp_path / "c.txt", (".json",))


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
def test_pool_workers_die_with_their_parent_and_never_write(tmp_path):
    """kill -9 of the parent: the worker is killed at once (no write after the parent died)."""
    script = textwrap.dedent(f"""
        import os, sys, time
        from pathlib import Path
        from lpvlane.procs import worker_pool

        def job(path):
            pid = os.getpid()
            Path(path + ".pid").write_text(str(pid))
            time.sleep(1.5)
            from lpvlane.atomic import atomic_write_text
            atomic_write_text(path, "written after the parent died")

        if __name__ == "__main__":
            pool = worker_pool(1)
            pool.submit(job, {str(tmp_path / 'late.txt')!r})
            time.sleep(60)
    """)
    (tmp_path / "parent.py").write_text(script)
    parent = subprocess.Popen([sys.executable, str(tmp_path / "parent.py")], cwd=tmp_path)
    pid_file = tmp_path / "late.txt.pid"
    t0 = time.time()
    while not (pid_file.exists() and pid_file.read_text()) and time.time() - t0 < 60:
        time.sleep(0.05)
    worker = int(pid_file.read_text())
    parent.kill()
    parent.wait()
    t0 = time.time()
    while _alive(worker) and time.time() - t0 < 3.0:
        time.sleep(0.05)
    assert not _alive(worker), "the worker survived its parent"
    time.sleep(2.0)  # past the worker's planned write
    assert not (tmp_path / "late.txt").exists()
    assert not list(tmp_path.glob(".late.txt.*"))


def test_write_guard_blocks_writes(tmp_path):
    from lpvlane.atomic import atomic_write_text, set_write_guard

    set_write_guard(lambda: False)
    try:
        with pytest.raises(OutputError, match="not written"):
            atomic_write_text(tmp_path / "x.txt", "late")
    finally:
        set_write_guard(None)
    assert list(tmp_path.iterdir()) == []


def test_manifest_is_plain_json(tmp_path):
    with OutputFolder(tmp_path / "r", "evaluate", inputs={"suite": "s1"}) as run:
        (run.staging / "x.json").write_text("{}")
        run.commit()
    man = json.loads((tmp_path / "r" / MANIFEST_NAME).read_text())
    assert man["schema"] == "lpvlane.run/1" and man["command"] == "evaluate"
    assert man["inputs"] == {"suite": "s1"} and len(man["files"]["x.json"]) == 64


def test_campaign_and_report_refuse_an_incomplete_or_stale_folder(work, capsys):
    """A folder with the artefacts but no complete manifest (killed run, older version)."""
    cli_fails(["campaign", str(work)], capsys, work, str(work), "no valid manifest")
    cli_fails(["report", str(work)], capsys, work, str(work), "no valid manifest")
    with OutputFolder(work / "rep", "reproduce") as run:
        (run.staging / "results.json").write_text("{}")
        run.commit()
    (work / "rep" / "results.json").write_text('{"forged": 1}')
    cli_fails(["campaign", str(work / "rep")], capsys, work, "results.json",
              "changed after the run")


def test_register_and_amend_keep_the_manifest_true(tmp_path):
    from lpvlane.outdir import amend, register_output

    out = tmp_path / "run"
    with OutputFolder(out, "reproduce") as run:
        (run.staging / "a.txt").write_text("a")
        run.commit()
    (out / "campaign.json").write_text("{}")
    assert "campaign.json" in register_output(out, out / "campaign.json")["files"]
    assert register_output(out, tmp_path / "elsewhere.json") is None
    with amend(out, command="reproduce"):
        assert read_manifest(out)["complete"] is False  # killed here: marked incomplete
        (out / "a.txt").write_text("redrawn")
        (out / "new.png").write_bytes(b"png")
    man = require_complete(out)
    assert {"a.txt", "campaign.json", "new.png"} == set(man["files"])
    with OutputFolder(out, "reproduce") as run:  # the next run removes the derived file
        (run.staging / "a.txt").write_text("second run")
        run.commit()
    assert not (out / "campaign.json").exists() and set(require_complete(out)["files"]) == {"a.txt"}


def test_in_place_folder_is_incomplete_while_running(tmp_path):
    out = tmp_path / "suite"
    with OutputFolder(out, "evaluate", in_place=True) as run:
        (out / "rows").mkdir()
        (out / "rows" / "a.parquet").write_text("row a")
        (run.staging / "summary.json").write_text("{}")
        run.commit()
    assert set(require_complete(out)["files"]) == {"rows/a.parquet", "summary.json"}
    with pytest.raises(RuntimeError):
        with OutputFolder(out, "evaluate", in_place=True):
            (out / "rows" / "b.parquet").write_text("row b, then killed")
            raise RuntimeError("killed")
    with pytest.raises(ConfigError, match="incomplete run"):
        require_complete(out)
    with OutputFolder(out, "evaluate", in_place=True) as run:  # the resumed run completes it
        run.commit()
    assert set(require_complete(out)["files"]) == {"rows/a.parquet", "rows/b.parquet",
                                                   "summary.json"}
