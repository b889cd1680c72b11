
import numpy as np
import pytest

from lpvlane.cli import main
from lpvlane.errors import ParameterError
from lpvlane.experiments.collect import CollectSettings, collect, read_theta, write_theta

TINY = CollectSettings(n_roads=1, road_length_m=1000.0)


@pytest.fixture(scope="module")
def tiny():
    return collect(TINY)


def test_contract_and_physics(tiny, tmp_path):
    p = tmp_path / "theta.npz"
    write_theta(p, tiny)
    d = read_theta(p)
    th = d["theta"]
    assert th.ndim == 2 and th.shape[1] == 5 and len(th) == len(d["t_s"]) == len(d["run_id"])
    np.testing.assert_allclose(th[:, 2], th[:, 1] / th[:, 0], rtol=1e-12)
    np.testing.assert_allclose(th[:, 4], th[:, 3] / th[:, 0], rtol=1e-12)
    assert np.all(th[:, 1] > 3e4) and np.all(th[:, 3] > 3e4)
    # 10 Hz sampling.
    assert np.allclose(np.diff(d["t_s"][:20]), 0.1)
    meta = d["meta"]
    for key in ("road_family", "seed", "rate_hz", "version", "runs", "settings"):
        assert key in meta
    assert meta["runs"][0]["road"].startswith("highway")


def test_deterministic_for_a_seed(tiny):
    again = collect(TINY)
    np.testing.assert_array_equal(again["theta"], tiny["theta"])


def test_settings_validated():
    with pytest.raises(ParameterError, match="n_roads"):
        CollectSettings(n_roads=0)
    with pytest.raises(ParameterError, match="speed_max_kph"):
        CollectSettings(speed_min_kph=80, speed_max_kph=60)


def test_cli_help_and_version(capsys):
    assert main([]) == 0
    assert "reproduce" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert "lpvlane" in capsys.readouterr().out


def test_cli_bad_files_give_one_line_errors(tmp_path, capsys):
    npz = tmp_path / "theta.npz"
    npz.write_bytes(b"PK\x03\x04\xea\xff binary")
    assert main(["design", str(npz), "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert str(npz) in err and "not a text file" in err and "reduction file" in err
    assert main(["simulate", str(npz), "--out", str(tmp_path / "r.parquet")]) == 2
    err = capsys.readouterr().err
    assert str(npz) in err and "controller file" in err
    assert main(["simulate", str(tmp_path / "none.json"), "--out", str(tmp_path / "x.txt")]) == 2
    assert ".parquet or .csv" in capsys.readouterr().err


def test_reproduce_config_errors_name_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[synthesis]\nalphaa = 3\n")
    assert main(["reproduce", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "alphaa" in capsys.readouterr().err
    bad.write_text("[collect]\nn_roads = 0\n")
    assert main(["reproduce", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "n_roads" in capsys.readouterr().err
