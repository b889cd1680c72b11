"""Suite road kinds: arc, s-bend, lane-change and OpenDRIVE import (vs scenariogeneration)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lpvlane.errors import ConfigError, ParameterError
from lpvlane.road.presets import road_from_spec
from lpvlane.road.xodr import read_xodr

xodr = pytest.importorskip("scenariogeneration.xodr")


def _write(path, geometries, start=(12.0, -7.0, 0.4), roads=1, poly=False):
    odr = xodr.OpenDrive("lpvlane-test")
    for rid in range(1, roads + 1):
        pv = xodr.PlanView(*start)
        for g in geometries:
            pv.add_geometry(g)
        if poly:
            pv.add_geometry(xodr.ParamPoly3(0, 1, 0, 0, 0, 0, 0.01, 0, "normalized", 20))
        lanes = xodr.Lanes()
        sec = xodr.LaneSection(0, xodr.standard_lane())
        sec.add_right_lane(xodr.standard_lane(3.6))
        lanes.add_lanesection(sec)
        odr.add_road(xodr.Road(rid, pv, lanes))
    odr.adjust_roads_and_lanes()
    odr.write_xml(str(path))
    return odr


def _geometry_starts(path):
    import xml.etree.ElementTree as ET

    return [(float(g.get("s")), float(g.get("x")), float(g.get("y")), float(g.get("hdg")))
            for g in ET.parse(path).getroot().find("road").findall("planView/geometry")]


def test_xodr_matches_scenariogeneration(tmp_path):
    geoms = [xodr.Line(80.0), xodr.Spiral(0.0, 0.02, 50.0), xodr.Arc(0.02, angle=1.1),
             xodr.Spiral(0.02, -0.015, 90.0), xodr.Arc(-0.015, length=70.0),
             xodr.Spiral(-0.015, 0.0, 40.0), xodr.Line(60.0)]
    f = tmp_path / "road.xodr"
    _write(f, geoms)
    road = read_xodr(f)
    starts = _geometry_starts(f)
    assert len(road.segments) == len(starts) == 7
    assert road.lane_width_m == pytest.approx(3.6)
    for s, x, y, hdg in starts:  # written by scenariogeneration's own geometry
        xy = road.position(s)
        assert np.hypot(xy[0] - x, xy[1] - y) < 1e-6
        assert abs(math.remainder(float(road.heading(s)) - hdg, 2 * math.pi)) < 1e-6
    # and its end point
    pv = road_from_spec({"kind": "xodr", "path": f.name}, base_dir=tmp_path)
    assert pv.length_m == pytest.approx(sum(g.length for g in geoms), abs=1e-9)


def test_xodr_bad_input_one_line(tmp_path):
    f = tmp_path / "poly.xodr"
    _write(f, [xodr.Line(50.0), xodr.Arc(0.01, length=30.0)], poly=True)
    with pytest.raises(ConfigError, match=r"poly\.xodr: road 1, geometry 2: unsupported "
                                          r"geometry <paramPoly3>") as exc:
        read_xodr(f)
    assert "\n" not in str(exc.value)
    two = tmp_path / "two.xodr"
    _write(two, [xodr.Line(50.0)], roads=2)
    with pytest.raises(ConfigError, match="give road_id"):
        read_xodr(two)
    assert read_xodr(two, "2").length_m == pytest.approx(50.0)
    import xml.etree.ElementTree as ET

    ok = tmp_path / "ok.xodr"
    _write(ok, [xodr.Line(50.0), xodr.Arc(0.01, length=30.0)])
    tree = ET.parse(ok)
    g1 = tree.getroot().find("road").findall("planView/geometry")[1]
    g1.set("x", str(float(g1.get("x")) + 0.01))  # a 1 cm gap before geometry 1
    gap = tmp_path / "gap.xodr"
    tree.write(gap)
    with pytest.raises(ConfigError, match=r"gap\.xodr: road 1, geometry 1: does not continue"):
        read_xodr(gap)


def test_parametric_kinds():
    a = road_from_spec({"kind": "arc", "radius_m": 80, "direction": "right", "angle_deg": 180,
                        "transition_m": 60, "approach_m": 50, "exit_m": 50})
    assert a.total_heading_change_rad == pytest.approx(-math.pi, abs=1e-12)
    assert a.max_abs_curvature == pytest.approx(1 / 80)
    s = road_from_spec({"kind": "s-bend", "radius_m": 100, "angle_deg": 60, "transition_m": 40})
    assert s.total_heading_change_rad == pytest.approx(0.0, abs=1e-12)
    lc = road_from_spec({"kind": "lane-change", "offset_m": -3.5, "length_m": 80})
    x, y, psi = lc.end_pose
    assert y == pytest.approx(-3.5, abs=1e-9) and psi == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.abs(np.diff(lc.curvature(np.linspace(0, lc.length_m, 4001)))) < 1e-3)
    with pytest.raises(ParameterError, match=r"ctx: road.angle_deg = 10 "):
        road_from_spec({"kind": "arc", "radius_m": 80, "angle_deg": 10}, "ctx")
    with pytest.raises(ConfigError, match=r"ctx: road.kind = 'spiral' is unknown"):
        road_from_spec({"kind": "spiral"}, "ctx")
    with pytest.raises(ConfigError, match=r"ctx: unknown road key\(s\) \['radius'\]"):
        road_from_spec({"kind": "arc", "radius": 80}, "ctx")
    with pytest.raises(ConfigError, match=r"ctx: road.offset_m = '3' has the wrong type"):
        road_from_spec({"kind": "lane-change", "offset_m": "3"}, "ctx")
