"""The one config schema: strict types, unknown and derived keys rejected, docs/config.md complete."""

from pathlib import Path

import pytest

from lpvlane.cli import main
from lpvlane.errors import ConfigError
from lpvlane.experiments.config import (DERIVED_KEYS, ExperimentSettings, load_settings,
                                        schema_rows, settings_toml)

ROOT = Path(__file__).resolve().parents[1]


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, words", [
    ('[loop]\nuse_true_state = "false"\n', ("loop.use_true_state", "'false'", "boolean")),
    ("[loop]\nseed = 1.5\n", ("loop.seed", "1.5", "integer")),
    ("[loop]\ncamera = 5\n", ("loop.camera", "table")),
    ("[synthesis]\nalhpa = 1\n", ("unknown key 'alhpa'", "[synthesis]", "alpha")),
    ("vehicel = 'x'\n", ("unknown key 'vehicel'", "top level")),
    ("[loop.camera]\nlookahead_m = 12\n", ("loop.camera.lookahead_m", "vehicle")),
    ("[design]\nvehicle = 'bmw_320i'\n", ("design.vehicle", "top-level vehicle")),
    ("[loop.camera]\nnoise_std_m = 'x'\n", ("loop.camera.noise_std_m", "number")),
    ("[synthesis]\nstate_scale = [1, 1]\n", ("synthesis.state_scale", "4 numbers")),
    ("[synthesis]\nalpha = -1\n", ("[synthesis]", "alpha", "-1")),
    ("[collect]\nn_roads = true\n", ("collect.n_roads", "integer")),
    ("loop = 3\n", ("loop", "table")),
])
def test_bad_values_are_one_line_errors(tmp_path, text, words):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load_settings(p)
    msg = str(exc.value)
    assert "\n" not in msg and str(p) in msg
    for w in words:
        assert w in msg, (w, msg)


def test_every_command_rejects_the_same_bad_file(tmp_path, capsys):
    p = _write(tmp_path, '[loop]\nuse_true_state = "false"\n')
    for argv in (["design", "r.json", "--out", str(tmp_path / "c.json")],
                 ["simulate", "c.json", "--out", str(tmp_path / "r.parquet")],
                 ["reproduce", "--out", str(tmp_path / "o")], ["config"]):
        assert main(argv + ["--config", str(p)]) == 2, argv
        err = capsys.readouterr().err
        assert "use_true_state" in err and err.count("\n") == 1, (argv, err)
    assert not (tmp_path / "o" / "results.json").exists()


def test_valid_file_and_none(tmp_path):
    p = _write(tmp_path, 'vehicle = "bmw_320i"\ncruise_speed_kph = 70\n[loop]\n'
                         'use_true_state = true\nlane_width_m = 3.75\n[synthesis]\n'
                         'gain_bound_rad = "none"\nstate_scale = [1, 1, 1, 1]\n'
                         '[design]\nkappa_max_1pm = 0.01\n')
    st = load_settings(p)
    assert st.loop.use_true_state is True and st.loop.lane_width_m == 3.75
    assert st.synthesis.gain_bound_rad is None and st.synthesis.state_scale == (1.0,) * 4
    assert st.cruise_speed_kph == 70.0 and st.design.kappa_max_1pm == 0.01
    # The printed effective settings are themselves a valid config of the same schema.
    q = _write(tmp_path, settings_toml(st))
    assert load_settings(q) == st


def test_schema_is_generic_and_documented():
    rows = schema_rows()
    keys = {(t, k) for t, k, *_ in rows}
    # fields come from the dataclasses, not a hand list
    import dataclasses

    from lpvlane.sim.closed_loop import ClosedLoopSettings
    from lpvlane.synthesis import SynthesisSettings

    for f in dataclasses.fields(ClosedLoopSettings):
        if not dataclasses.is_dataclass(getattr(ClosedLoopSettings(), f.name)):
            assert ("loop", f.name) in keys, f.name
    for f in dataclasses.fields(SynthesisSettings):
        if f.name != "notes":
            assert ("synthesis", f.name) in keys, f.name
    doc = (ROOT / "docs" / "config.md").read_text()
    missing = [f"{t}.{k}" for t, k, *_ in rows if f"`{k}`" not in doc]
    assert not missing, f"docs/config.md lacks {missing}: regenerate with `lpvlane config --update-doc docs/config.md`"
    undocumented = [f"{t}.{k}" for t, k, _, _, _, d in rows if not d.strip()]
    assert not undocumented, f"fields without a docstring entry: {undocumented}"
    assert set(DERIVED_KEYS) - {"design.vehicle"} <= {f"{t}.{k}" for t, k, *_ in rows}
    assert ExperimentSettings().synthesis_settings() == SynthesisSettings()


def test_optional_nested_settings_are_tables_too(tmp_path):
    """A settings class of ``X | None`` (as a helper may add) is a table, or "none"."""
    import dataclasses as dc

    from lpvlane.experiments import config as cfg

    @dc.dataclass(frozen=True)
    class Inner:
        """Inner.

        Attributes
        ----------
        gain_1ps : a gain [1/s].
        """

        gain_1ps: float = 1.0

    @dc.dataclass(frozen=True)
    class Outer:
        """Outer.

        Attributes
        ----------
        inner : optional inner settings.
        flag : a flag.
        """

        inner: Inner | None = None
        flag: bool = False

    got = cfg._override(Outer(), {"inner": {"gain_1ps": 2}, "flag": True}, "", "f.toml")
    assert got == Outer(Inner(2.0), True)
    assert cfg._override(got, {"inner": "none"}, "", "f.toml").inner is None
    with pytest.raises(ConfigError, match="inner = 3"):
        cfg._override(Outer(), {"inner": 3}, "", "f.toml")
    with pytest.raises(ConfigError, match="unknown key 'gain'"):
        cfg._override(Outer(), {"inner": {"gain": 2}}, "", "f.toml")
