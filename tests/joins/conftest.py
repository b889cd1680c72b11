"""Shared, session-scoped artefacts of the join tests: ONE real pipeline run, files in between.

collect (1 road, 1000 m) -> theta.npz -> build_reduction -> reduction.json -> design
(lpv-reduced on the tight simplex, lpv-full on the box, lti) -> controller.json -> online
controller. Every join test reads these instead of re-running a stage.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lpvlane.experiments.collect import CollectSettings, collect, read_theta, write_theta
from lpvlane.lpv import build_reduction, load_reduction, read_reduction_dict, write_reduction
from lpvlane.synthesis import SynthesisSettings, controller_dict, design, load_controller
from lpvlane.synthesis.export import write_controller_json
from lpvlane.vehicle import lane_keeping_lpv, load_tyre, load_vehicle

JOIN_COLLECT = CollectSettings(n_roads=1, road_length_m=1000.0, seed=3)


@pytest.fixture(scope="session")
def j_vehicle():
    return load_vehicle()


@pytest.fixture(scope="session")
def j_tyre(j_vehicle):
    return load_tyre(j_vehicle.tyre)


@pytest.fixture(scope="session")
def j_lpv(j_vehicle):
    return lane_keeping_lpv(j_vehicle)


@pytest.fixture(scope="session")
def j_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("joins")


@pytest.fixture(scope="session")
def j_collected(j_dir, j_vehicle, j_tyre):
    data = collect(JOIN_COLLECT, j_vehicle, j_tyre)
    write_theta(j_dir / "theta.npz", data)
    return read_theta(j_dir / "theta.npz")


@pytest.fixture(scope="session")
def j_theta(j_collected):
    return j_collected["theta"]


_REDUCTIONS: dict = {}


def _reduction(kind, j_dir, j_theta):
    if kind not in _REDUCTIONS:
        red = build_reduction(j_theta, m=3, polytope=kind, full_candidates=False,
                              data_file="theta.npz")
        path = write_reduction(j_dir / f"reduction-{kind}.json", red)
        _REDUCTIONS[kind] = (load_reduction(path), read_reduction_dict(path))
    return _REDUCTIONS[kind]


@pytest.fixture(scope="session", params=["tight-simplex", "box"])
def j_reduction(request, j_dir, j_theta):
    """(Reduction loaded back from reduction.json, its dict) for both polytope kinds."""
    return _reduction(request.param, j_dir, j_theta)


_DESIGNS: dict = {}


def make_controller(kind, reduction_dict, lpv, vehicle, theta, path):
    """Design ``kind`` (no alpha_max search), write controller.json, load it (verified)."""
    key = (kind, reduction_dict["polytope"]["type"])
    if key not in _DESIGNS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = design(kind, reduction_dict, lpv, SynthesisSettings(), theta,
                       with_alpha_max=False)
        write_controller_json(controller_dict(d, vehicle, reduction_dict), path)
        _DESIGNS[key] = (d, load_controller(path))
    return _DESIGNS[key]


def _reduced(red_rd, j_lpv, j_vehicle, j_theta, j_dir):
    red, rd = red_rd
    d, ctrl = make_controller("lpv-reduced", rd, j_lpv, j_vehicle, j_theta,
                              j_dir / f"reduced-{rd['polytope']['type']}.json")
    return red, rd, d, ctrl


@pytest.fixture(scope="session")
def j_reduced(j_reduction, j_lpv, j_vehicle, j_theta, j_dir):
    """(Reduction, reduction dict, Design, OnlineController) of the lpv-reduced design, for the
    tight simplex and the box."""
    return _reduced(j_reduction, j_lpv, j_vehicle, j_theta, j_dir)


@pytest.fixture(scope="session")
def j_tight(j_dir, j_theta, j_lpv, j_vehicle):
    """As ``j_reduced`` for the default polytope (tight simplex) only."""
    return _reduced(_reduction("tight-simplex", j_dir, j_theta), j_lpv, j_vehicle, j_theta,
                    j_dir)


@pytest.fixture(scope="session")
def j_box_reduction(j_dir, j_theta):
    """(Reduction, dict) with the box polytope only."""
    return _reduction("box", j_dir, j_theta)
