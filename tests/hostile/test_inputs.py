"""Hostile and broken input files (#14 items 7, 11, 12; #15 item 1): each gives exit code 2, one
stderr line naming the file, the key and what is allowed, and writes nothing."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from hostile_helpers import cli_fails, edit_json

DEEP = "[" * 200000 + "]" * 200000
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x01" + bytes(range(256))


def _design(work, red="reduction.json", *extra):
    return ["design", str(work / red), "--design", "lti", "--out", str(work / "new.json"), *extra]


def _simulate(work, ctrl="lti.json", *extra):
    return ["simulate", str(work / ctrl), "--road", "interchange", "--out",
            str(work / "run.parquet"), *extra]


# --- theta.npz -------------------------------------------------------------------------------
def test_truncated_theta_npz(work, capsys):
    raw = (work / "theta.npz").read_bytes()
    (work / "theta.npz").write_bytes(raw[: len(raw) // 2])  # BadZipFile
    cli_fails(_design(work, "reduction.json", "--theta", str(work / "theta.npz")), capsys, work,
              str(work / "theta.npz"), "truncated or not an .npz archive")
    (work / "empty.npz").write_bytes(b"")  # EOFError inside numpy
    cli_fails(_design(work, "reduction.json", "--theta", str(work / "empty.npz")), capsys, work,
              str(work / "empty.npz"), "truncated or not an .npz archive")
    (work / "theta.npz").write_bytes(raw[:30])
    cli_fails(["reduce", str(work / "theta.npz"), "--out", str(work / "r2.json")], capsys, work,
              str(work / "theta.npz"))


def test_theta_npz_wrong_shape_and_nan(work, capsys):
    np.savez(work / "bad.npz", theta=np.ones((10, 3)))
    cli_fails(_design(work, "reduction.json", "--theta", str(work / "bad.npz")), capsys, work,
              "bad.npz", "theta has shape (10, 3)", "(n, 5)")
    th = np.ones((10, 5))
    th[3, 2] = np.nan
    np.savez(work / "bad.npz", theta=th)
    cli_fails(["reduce", str(work / "bad.npz"), "--out", str(work / "r2.json")], capsys, work,
              "bad.npz", "non-finite")


# --- reduction.json --------------------------------------------------------------------------
@pytest.mark.parametrize("case, change, needles", [
    ("missing key", lambda d: {k: v for k, v in d.items() if k != "U_s"}, ["missing key(s) ['U_s']"]),
    ("NaN", lambda d: json.dumps(d).replace("]]", ", NaN]]", 1), ["NaN", "finite"]),
    ("null top level", lambda d: "null", ["top level is null", "JSON object"]),
    ("list top level", lambda d: "[1, 2]", ["top level is list"]),
    ("deep nesting", lambda d: DEEP, ["nested too deeply"]),
    ("wrong U_s shape", lambda d: {**d, "U_s": d["U_s"][:2]}, ["U_s has shape (2, 3)", "(5, 3)"]),
    ("string in a vertex", lambda d: {**d, "polytope": {**d["polytope"], "vertices_eta": "x"}},
     ["polytope.vertices_eta has str"]),
    ("bad normalisation", lambda d: {**d, "normalization": {**d["normalization"],
                                                            "scale": [0, 1, 1, 1, 1]}},
     ["normalization.scale", "positive"]),
    ("string m", lambda d: {**d, "m": "3"}, ["m = '3'", "integer"]),
    ("not a reduction", lambda d: {**d, "schema": "lpvlane.controller/1"},
     ["schema", "lpvlane.reduction/1"]),
])
def test_broken_reduction_json(work, capsys, case, change, needles):
    edit_json(work / "reduction.json", change)
    cli_fails(_design(work), capsys, work, str(work / "reduction.json"), *needles)


def test_reduction_json_that_is_binary_or_a_folder(work, capsys):
    cli_fails(_design(work, "theta.npz"), capsys, work, "theta.npz", "not a text file")
    (work / "adir.json").mkdir()
    cli_fails(_design(work, "adir.json"), capsys, work, "adir.json", "is a directory")
    cli_fails(_design(work, "missing.json"), capsys, work, "missing.json", "not found")


def test_data_file_is_relative_to_reduction_json_and_hash_checked(work, tmp_path_factory,
                                                                    capsys, monkeypatch):
    """A stranger's theta.npz in the working directory is never read (#14 item 7)."""
    import warnings

    from lpvlane.experiments.design import run_design

    red = json.loads((work / "reduction.json").read_text())
    assert red["data_file"] == "theta.npz" and len(red["data_sha256"]) == 64
    stranger = tmp_path_factory.mktemp("cwd")
    th = np.load(work / "theta.npz")["theta"]
    np.savez(stranger / "theta.npz", theta=th * np.array([1.0, 0.5, 0.5, 2.0, 2.0]))
    monkeypatch.chdir(stranger)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        here = run_design(work / "reduction.json", "lti")
        explicit = run_design(work / "reduction.json", "lti", theta_npz=work / "theta.npz")
    assert here.gamma_required == explicit.gamma_required
    # the named file changed after the reduction: refused, naming both files
    np.savez(work / "theta.npz", theta=th[:-5])
    cli_fails(_design(work), capsys, work, str(work / "theta.npz"), "data_sha256",
              "reduction.json")


# --- configuration files ---------------------------------------------------------------------
@pytest.mark.parametrize("command", ["design", "simulate", "reproduce"])
def test_config_that_is_a_png_or_a_directory(work, capsys, command):
    (work / "cfg.toml").write_bytes(PNG)
    (work / "cfgdir.toml").mkdir()
    argv = {"design": _design(work), "simulate": _simulate(work),
            "reproduce": ["reproduce", "--out", str(work / "rep")]}[command]
    cli_fails(argv + ["--config", str(work / "cfg.toml")], capsys, work, "cfg.toml",
              "not a text file")
    cli_fails(argv + ["--config", str(work / "cfgdir.toml")], capsys, work, "cfgdir.toml",
              "is a directory")


def test_bad_road_name_fails_before_collection(work, capsys):
    (work / "cfg.toml").write_text('road = "nowhere"\n')
    line = cli_fails(["reproduce", "--config", str(work / "cfg.toml"), "--out",
                      str(work / "rep")], capsys, work, "nowhere")
    assert "interchange" in line  # names what is allowed
    assert not (work / "rep").exists()


# --- controller.json -------------------------------------------------------------------------
@pytest.mark.parametrize("case, change, needles", [
    ("wrong gain shape", lambda d: {**d, "gains": [[[1.0, 2.0, 3.0]]]},
     ["gains has shape (1, 1, 3)", "(n, 1, 4)"]),
    ("wrong P shape", lambda d: {**d, "P": [[1.0]]}, ["P has shape (1, 1)", "(4, 4)"]),
    ("NaN alpha", lambda d: json.dumps({**d, "alpha": 0.5}).replace('"alpha": 0.5',
                                                                    '"alpha": NaN'),
     ["alpha = nan", "finite number"]),
    ("string alpha", lambda d: {**d, "alpha": "0.5"}, ["alpha = '0.5'", "finite number"]),
    ("null top level", lambda d: "null", ["top level is null"]),
    ("deep nesting", lambda d: DEEP, ["nested too deeply"]),
    ("missing P", lambda d: {k: v for k, v in d.items() if k != "P"}, ["missing key(s) ['P']"]),
    ("null vehicle", lambda d: {**d, "vehicle": None}, ["vehicle is null"]),
    ("model count", lambda d: {**d, "vertex_models": d["vertex_models"] * 2},
     ["vertex_models has 2 entries"]),
    ("string in A", lambda d: {**d, "vertex_models": [{**d["vertex_models"][0], "A": "eye"}]},
     ["vertex_models[0].A has str"]),
    ("invalid JSON", lambda d: json.dumps(d)[:-20], ["invalid JSON"]),
])
def test_broken_controller_json(work, capsys, case, change, needles):
    edit_json(work / "lti.json", change)
    cli_fails(_simulate(work), capsys, work, str(work / "lti.json"), *needles)


def test_controller_json_binary_or_folder(work, capsys):
    cli_fails(_simulate(work, "theta.npz"), capsys, work, "theta.npz", "not a text file")
    (work / "c.json").mkdir()
    cli_fails(_simulate(work, "c.json"), capsys, work, "c.json", "is a directory")


# --- vehicle identity (#15 item 1) -----------------------------------------------------------
def test_design_uses_the_data_vehicle(work):
    """Data collected with another vehicle: the design is for that vehicle, not bmw_320i."""
    import warnings

    from lpvlane.atomic import sha256_obj
    from lpvlane.experiments.design import run_design

    def heavier(d):
        plant = d["data_meta"]["plant"]
        plant["params"]["vehicle"]["mass_kg"] *= 1.5
        plant["params"]["vehicle"]["sprung_mass_kg"] *= 1.5
        plant["vehicle_name"] = "heavy"
        # a consistent record of another plant (the design drives it to choose its preview)
        plant["sha256"] = sha256_obj(plant["params"])
        return d

    edit_json(work / "reduction.json", heavier)
    mass = json.loads((work / "reduction.json").read_text())["data_meta"]["plant"]["params"][
        "vehicle"]["mass_kg"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_design(work / "reduction.json", "lti", out=work / "heavy.json")
    ctrl = json.loads((work / "heavy.json").read_text())
    assert ctrl["vehicle"]["mass_kg"] == pytest.approx(mass)
    assert ctrl["vehicle"]["name"] == "heavy"


def test_design_vehicle_mismatch_is_an_error(work, capsys):
    (work / "cfg.toml").write_text('vehicle = "ford_escort"\n')
    cli_fails(_design(work, "reduction.json", "--config", str(work / "cfg.toml")), capsys, work,
              "bmw_320i", "ford_escort", "differs")


def test_simulate_checks_every_plant_parameter(work, capsys):
    """A tyre coefficient alone differs: the plant hash catches it (the five lateral-model
    numbers of the file are all equal)."""
    def other_tyre(d):
        d["plant"]["params"]["tyre"]["PDY1"] = float(d["plant"]["params"]["tyre"]["PDY1"]) + 0.01
        from lpvlane.atomic import sha256_obj

        d["plant"]["sha256"] = sha256_obj(d["plant"]["params"])
        return d

    edit_json(work / "lti.json", other_tyre)
    cli_fails(_simulate(work), capsys, work, "lti.json", "tyre.PDY1", "--allow-vehicle-mismatch")
    (work / "cfg.toml").write_text('vehicle = "ford_escort"\n')
    shutil.copy(work / "lti.json", work / "lti2.json")
    cli_fails(_simulate(work, "lti2.json", "--config", str(work / "cfg.toml")), capsys, work,
              "ford_escort", "vehicle.")


# --- reproduce -------------------------------------------------------------------------------
def test_reproduce_with_infeasible_synthesis_exits_non_zero(tmp_path, capsys):
    """#14 item 12: no controllers and no runs is an error, not exit 0; nothing is swapped in."""
    import warnings

    from lpvlane.cli import main
    from lpvlane.errors import ConfigError
    from lpvlane.outdir import require_complete

    cfg = tmp_path / "cfg.toml"
    cfg.write_text("workers = 1\n[collect]\nn_roads = 1\nroad_length_m = 1000.0\n"
                   "[synthesis]\nalpha = 15.0\n")
    out = tmp_path / "rep"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["reproduce", "--config", str(cfg), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc != 0 and len(lines) == 1 and "Traceback" not in err
    assert "design lti is infeasible" in lines[0] and "alpha = 15" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == [".lpvlane.lock"]  # staging removed
    with pytest.raises(ConfigError):
        require_complete(out)


def test_a_design_that_its_own_verification_refuses_is_never_written(work):
    """run_design re-verifies the record before writing it: gentle-road gains that fail are
    dropped with a warning (the curve gains keep the certificate), any other failure is a
    CertificateError naming the check."""
    import dataclasses
    import warnings

    import numpy as np

    from lpvlane.errors import CertificateError
    from lpvlane.experiments.design import (design_record, design_vehicle, run_design,
                                            verified_record)
    from lpvlane.lpv.io import DESIGN_REQUIRED, read_reduction_dict
    from lpvlane.synthesis import SynthesisSettings
    from lpvlane.synthesis.export import verify_controller_json

    red = read_reduction_dict(work / "reduction.json", DESIGN_REQUIRED)
    veh, plant = design_vehicle(red)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = run_design(work / "reduction.json", "lpv-reduced-robust",
                       settings=SynthesisSettings(design_preview=False))
    d.extra["gain_blend"] = {"gains_gentle": (3.0 * np.asarray(d.gains)).tolist(),
                             "ay_mps2": [1.0, 1.8], "applied": True}
    assert not verify_controller_json(design_record(d, veh, red, plant)).certified
    with pytest.warns(RuntimeWarning, match="gentle-road gains fail re-verification"):
        rec = verified_record(d, lambda: design_record(d, veh, red, plant), "lpv-reduced-robust")
    assert "gain_blend" not in rec and verify_controller_json(rec).certified
    bad = dataclasses.replace(d, gains=50.0 * np.asarray(d.gains))
    with pytest.raises(CertificateError, match="would fail re-verification"):
        verified_record(bad, lambda: design_record(bad, veh, red, plant), "lpv-reduced-robust")


def test_a_new_residual_p_keeps_the_gentle_gains_only_if_it_certifies_them(work):
    """The cause found in session 16: the residual certificate may replace the design's P by
    a fixed-gain analysis of the curve gains alone; the gentle gains, which share P, are kept
    only if that P certifies them too."""
    import warnings

    import numpy as np

    from lpvlane.experiments.design import design_vehicle, run_design
    from lpvlane.lpv.io import DESIGN_REQUIRED, read_reduction_dict
    from lpvlane.synthesis import SynthesisSettings
    from lpvlane.synthesis.residual import _drop_gentle_gains_unless_certified
    from lpvlane.vehicle import lane_keeping_lpv

    red = read_reduction_dict(work / "reduction.json", DESIGN_REQUIRED)
    lpv = lane_keeping_lpv(design_vehicle(red)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = run_design(work / "reduction.json", "lpv-reduced-robust",
                       settings=SynthesisSettings(design_preview=False))
    sps = d.extra.get("stiffness_set")
    d.extra["gain_blend"] = {"gains_gentle": np.asarray(d.gains).tolist(), "ay_mps2": [1, 2]}
    _drop_gentle_gains_unless_certified(d, lpv, d.P, d.tau, sps)
    assert d.extra["gain_blend"] is not None  # the curve gains themselves: certified by P
    from lpvlane.experiments.design import format_table

    assert "gentle-road gains" in format_table(d) and "used below a_y 1-2 m/s^2" in \
        format_table(d)
    d.extra["gain_blend"] = {"gains_gentle": (3.0 * np.asarray(d.gains)).tolist(),
                             "ay_mps2": [1, 2]}
    _drop_gentle_gains_unless_certified(d, lpv, d.P, d.tau, sps)
    assert d.extra["gain_blend"] is None
    assert "does not certify the gentle gains" in d.extra["gain_blend_status"]["status"]
    assert "gentle-road gains" in format_table(d) and "not used: " in format_table(d)
    # the reason is written to controller.json, and the file still verifies
    from lpvlane.experiments.design import design_record
    from lpvlane.synthesis.export import verify_controller_json

    veh, plant = design_vehicle(red)
    rec = design_record(d, veh, red, plant)
    assert "gain_blend" not in rec
    assert rec["gain_blend_status"]["applied"] is False
    assert "does not certify the gentle gains" in rec["gain_blend_status"]["status"]
    assert verify_controller_json(rec).certified
