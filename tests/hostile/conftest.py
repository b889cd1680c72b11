"""Shared artefacts of the hostile-input tests: one small real pipeline (collect -> reduce ->
lti design, ~5 s); helpers are in hostile_helpers.py."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def pipeline(tmp_path_factory) -> Path:
    """A folder with a real theta.npz, reduction.json and controller (lti) of one short road."""
    from lpvlane.experiments.collect import CollectSettings, collect, write_theta
    from lpvlane.experiments.design import run_design
    from lpvlane.experiments.reduce import run_reduce

    d = tmp_path_factory.mktemp("hostile_pipeline")
    write_theta(d / "theta.npz", collect(CollectSettings(n_roads=1, road_length_m=1000.0)))
    run_reduce(d / "theta.npz", d / "reduction.json", full_candidates=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_design(d / "reduction.json", "lti", out=d / "lti.json")
    for p in d.iterdir():
        p.chmod(0o444)  # the shared originals: tests copy them, never change them
    return d


@pytest.fixture()
def work(tmp_path, pipeline) -> Path:
    """A private copy of the pipeline's files (writable)."""
    for p in pipeline.iterdir():
        shutil.copy(p, tmp_path / p.name)
        (tmp_path / p.name).chmod(0o644)
    return tmp_path
