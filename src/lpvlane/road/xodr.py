"""OpenDRIVE import: the reference line of one road's ``planView`` as an lpvlane :class:`Road`.

Supported geometry records (OpenDRIVE 1.4-1.8): ``<line/>`` -> :class:`Straight`,
``<arc curvature=k/>`` -> :class:`Arc` (``k = 0`` -> :class:`Straight`) and
``<spiral curvStart curvEnd/>`` -> :class:`Clothoid` - all three exactly, since lpvlane's
segments are the same curves. ``paramPoly3`` and ``poly3`` are not arc-length parametrised
curves of these types and are rejected (an exact import would need a new segment kind).

Validation is strict: each record's start pose (``x``, ``y``, ``hdg``, ``s``) must continue the
previous record's end within 1e-3 m / 1e-4 rad (a road with gaps cannot be driven as one
line); any problem raises :class:`~lpvlane.errors.ConfigError` in one line naming the file,
the road id and the geometry index. The lane width is the first right lane's ``width a`` at
``s = 0`` if present (else 3.5 m); lpvlane drives the reference line itself.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from lpvlane.errors import ConfigError, LpvlaneError
from lpvlane.road.geometry import Arc, Clothoid, Road, Segment, Straight

__all__ = ["read_xodr", "road_ids"]

_POS_TOL_M = 1e-3
_HDG_TOL_RAD = 1e-4


def _parse(path: Path) -> ET.Element:
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise ConfigError(f"OpenDRIVE file not found: {path}") from None
    except (ET.ParseError, OSError) as exc:
        raise ConfigError(f"{path}: not a readable OpenDRIVE (XML) file: {exc}") from None
    if root.tag != "OpenDRIVE":
        raise ConfigError(f"{path}: root element is <{root.tag}>, expected <OpenDRIVE>")
    return root


def road_ids(path: str | Path) -> list[str]:
    """Ids of the ``<road>`` elements of an OpenDRIVE file, in file order."""
    return [str(r.get("id")) for r in _parse(Path(path)).findall("road")]


def _float(el: ET.Element, attr: str, where: str) -> float:
    raw = el.get(attr)
    try:
        v = float(raw)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: attribute {attr}={raw!r} is missing or not a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"{where}: attribute {attr}={raw!r} is not finite")
    return v


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _lane_width(road: ET.Element) -> float:
    lane = road.find("lanes/laneSection/right/lane")
    width = lane.find("width") if lane is not None else None
    if width is None or width.get("a") is None:
        return 3.5
    try:
        w = float(width.get("a", "3.5"))
    except ValueError:
        return 3.5
    return w if 0.0 < w <= 10.0 else 3.5


def read_xodr(path: str | Path, road_id: str | None = None) -> Road:
    """Read the planView of road ``road_id`` (default: the only road of the file).

    Parameters
    ----------
    path : str or Path
        OpenDRIVE file (.xodr).
    road_id : str, optional
        ``id`` of the ``<road>``; required when the file has more than one road.

    Returns
    -------
    Road
        Starting at the first record's (x, y, hdg), named ``xodr:<file stem>:<road id>``.

    Raises
    ------
    ConfigError
        Unreadable file, unknown or ambiguous road id, unsupported geometry, gaps.
    """
    p = Path(path)
    root = _parse(p)
    roads = root.findall("road")
    ids = [str(r.get("id")) for r in roads]
    if not roads:
        raise ConfigError(f"{p}: no <road> element")
    if road_id is None:
        if len(roads) > 1:
            raise ConfigError(f"{p}: {len(roads)} roads, give road_id (one of {ids})")
        road = roads[0]
    else:
        if str(road_id) not in ids:
            raise ConfigError(f"{p}: road_id {road_id!r} not found; roads: {ids}")
        road = roads[ids.index(str(road_id))]
    rid = str(road.get("id"))
    geoms = road.findall("planView/geometry")
    if not geoms:
        raise ConfigError(f"{p}: road {rid}: planView has no <geometry>")
    segs: list[Segment] = []
    starts: list[tuple[float, float, float, float]] = []
    for i, g in enumerate(geoms):
        where = f"{p}: road {rid}, geometry {i}"
        s, x, y, hdg = (_float(g, a, where) for a in ("s", "x", "y", "hdg"))
        length = _float(g, "length", where)
        if length <= 0.0:
            raise ConfigError(f"{where}: length={length} must be > 0")
        kids = [c for c in g if c.tag != "userData"]
        if len(kids) != 1:
            raise ConfigError(f"{where}: expected one of <line>, <arc>, <spiral>, found "
                              f"{[c.tag for c in kids]}")
        rec = kids[0]
        try:
            if rec.tag == "line":
                seg: Segment = Straight(length)
            elif rec.tag == "arc":
                k = _float(rec, "curvature", where)
                seg = Straight(length) if k == 0.0 else Arc(length, 1.0 / abs(k),
                                                            "left" if k > 0 else "right")
            elif rec.tag == "spiral":
                seg = Clothoid(length, _float(rec, "curvStart", where),
                               _float(rec, "curvEnd", where))
            else:
                raise ConfigError(f"{where}: unsupported geometry <{rec.tag}>; supported: "
                                  "line, arc, spiral")
        except ConfigError:
            raise
        except LpvlaneError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        segs.append(seg)
        starts.append((s, x, y, hdg))
    s0, x0, y0, h0 = starts[0]
    out = Road(segs, x0, y0, h0, name=f"xodr:{p.stem}:{rid}", lane_width_m=_lane_width(road))
    # every record must start where lpvlane's exact geometry of the previous ones ends
    s_join = out.segment_starts_m
    for i in range(1, len(starts)):
        s, x, y, hdg = starts[i]
        (px, py), ph = out.position(s_join[i]), float(out.heading(s_join[i]))
        gap, dh = math.hypot(x - px, y - py), abs(_wrap(hdg - ph))
        ds = abs((s - s0) - s_join[i])
        if gap > _POS_TOL_M or dh > _HDG_TOL_RAD or ds > _POS_TOL_M:
            raise ConfigError(
                f"{p}: road {rid}, geometry {i}: does not continue geometry {i - 1} (position "
                f"gap {gap:.3g} m, heading gap {dh:.3g} rad, s gap {ds:.3g} m)")
    return out
