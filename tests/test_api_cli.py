"""CLI behaviour a user meets first: help with defaults, the validation extra, bad input files."""

from __future__ import annotations

import importlib.util

import pytest

from lpvlane import cli
from lpvlane.cli import build_parser, main


def test_help_shows_defaults(capsys):
    for cmd in ("collect", "reduce", "design", "simulate", "reproduce", "plot"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        out = capsys.readouterr().out
        assert "(default:" in out, cmd


def test_every_handler_has_a_parser():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == set(cli.HANDLERS)


def test_validate_plant_without_peer_names_the_extra(monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "vehiclemodels" else real(name, *a))
    assert main(["validate-plant", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "lpvlane[validation]" in err and err.count("\n") == 1


def test_m_range_is_the_same_message(tmp_path, capsys):
    """--m 0 and --m 7 name the same allowed range (once they disagreed)."""
    msgs = []
    for m in ("0", "7"):
        with pytest.raises(SystemExit):
            main(["reduce", str(tmp_path / "t.npz"), "--m", m])
        last = capsys.readouterr().err.strip().splitlines()[-1]
        msgs.append(last.replace(f"'{m}'", "M").replace(f" {m} ", " M "))
    assert msgs[0] == msgs[1] and "5" in msgs[0], msgs


def test_reduce_names_a_wrong_file_type(tmp_path, capsys):
    js = tmp_path / "results.json"
    js.write_text('{"a": 1}')
    png = tmp_path / "fig.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    for p, kind in ((js, "JSON/text"), (png, "binary data")):
        assert main(["reduce", str(p), "--out", str(tmp_path / "r.json")]) == 2
        err = capsys.readouterr().err
        assert "not a NumPy .npz archive" in err and kind in err and "pickled" not in err
    assert not (tmp_path / "r.json").exists()


def test_heartbeat_speaks_after_silence():
    import io
    import time

    buf = io.StringIO()
    beat = cli._Heartbeat("design lpv-full", period_s=0.2, stream=buf)
    time.sleep(1.5)
    beat.close()
    assert "still working: design lpv-full" in buf.getvalue()


def test_readme_lists_every_command():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    missing = [c for c in cli.HANDLERS if f"lpvlane {c}" not in readme]
    assert not missing, f"README's pipeline does not show {missing}"
