"""Road presets: the interchange test manoeuvre, a seeded highway family for data collection,
and the parametric kinds of scenario suites (``arc``, ``s-bend``, ``lane-change``), plus roads
read from OpenDRIVE files (``xodr``, :mod:`lpvlane.road.xodr`).

All parametric presets have zero bank and start at the origin heading east (``psi = 0``).
:func:`road_from_spec` builds any of them from a TOML/JSON table ``{kind = ..., ...}`` with
strict key and type checks (the scenario-suite interface).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Callable

import numpy as np

from lpvlane.errors import ConfigError, ParameterError
from lpvlane.validation import check_choice, check_int, check_range
from lpvlane.road.geometry import Arc, Clothoid, Road, Segment, Straight

__all__ = ["interchange", "highway", "highway_family", "arc", "s_bend", "lane_change",
           "get_road", "road_from_spec", "ROAD_NAMES", "ROAD_KINDS"]


def interchange(
    approach_m: float = 200.0,
    transition_m: float = 60.0,
    radius_m: float = 80.0,
    arc_angle_deg: float | None = None,
    exit_m: float = 200.0,
    direction: str = "left",
    lane_width_m: float = 3.5,
) -> Road:
    """Cloverleaf-loop ramp: straight, clothoid entry, tight arc, clothoid exit, straight.

    Default: 200 m straight, 60 m clothoid 0 -> 1/80 1/m, 80 m radius arc, 60 m clothoid back to
    0, 200 m straight; LEFT turn (positive curvature). By default the arc angle is chosen so the
    TOTAL heading change is 270 deg (a cloverleaf loop): the clothoids add
    ``transition_m / radius_m`` rad = 42.97 deg, so the arc alone turns 227.03 deg. Length
    836.99 m. As on a real cloverleaf the exit straight passes over the approach straight (a
    bridge): the centre lines cross near s = 148 m and s = 689 m, so a projection there is
    ambiguous without ``s_hint`` - the control loop must pass the previous ``s_m`` as hint.

    Parameters
    ----------
    approach_m, exit_m : float
        Straight lengths [m].
    transition_m : float
        Length of each clothoid [m].
    radius_m : float
        Arc radius [m].
    arc_angle_deg : float, optional
        Heading change of the arc alone [deg], in (0, 360); default gives 270 deg in total.
    direction : {"left", "right"}
        Turning direction.
    lane_width_m : float
        Lane width [m].
    """
    if direction not in ("left", "right"):
        raise ParameterError("direction", direction, "'left' or 'right'", "interchange")
    if not (radius_m >= 1.0 and transition_m > 0.0):
        raise ParameterError("radius_m", radius_m, ">= 1 m (with transition_m > 0)", "interchange")
    if arc_angle_deg is None:
        arc_angle_deg = 270.0 - math.degrees(transition_m / radius_m)
    if not (0.0 < arc_angle_deg < 360.0):
        raise ParameterError("arc_angle_deg", arc_angle_deg, "(0, 360) deg", "interchange")
    sign = 1.0 if direction == "left" else -1.0
    k = sign / radius_m
    segs: list[Segment] = [
        Straight(approach_m),
        Clothoid(transition_m, 0.0, k),
        Arc.from_angle(arc_angle_deg, radius_m, direction),
        Clothoid(transition_m, k, 0.0),
        Straight(exit_m),
    ]
    return Road(segs, name=f"interchange-{direction}", lane_width_m=lane_width_m)


def highway(
    seed: int = 0,
    index: int = 0,
    length_m: float | None = None,
    min_radius_m: float = 400.0,
    max_radius_m: float = 2500.0,
    lane_width_m: float = 3.75,
) -> Road:
    """Seeded highway: straights and clothoid-arc-clothoid curves of both directions.

    Deterministic for a given ``(seed, index)`` (``numpy.random.default_rng([seed, index])``).
    Structure: a 200-400 m straight, then curves (clothoids 60-150 m, arcs 100-600 m, radius
    log-uniform in ``[min_radius_m, max_radius_m]``) separated by 100-400 m straights, ending with
    a straight of at least 200 m. Every road has at least two curves and at least one of each
    direction; the direction is flipped when the heading would leave +-100 deg of the start
    (no loops, so the road never crosses itself). The length is ``length_m`` if given, else drawn
    uniformly from [2000, 5000] m; the result is within a few hundred metres above that target
    (the final straight is what is left, at least 200 m; at most ~800 m above the target).

    Parameters
    ----------
    seed, index : int
        Non-negative integers selecting the road.
    length_m : float, optional
        Target length [m], in [1000, 50000].
    min_radius_m, max_radius_m : float
        Radius range [m], ``100 <= min_radius_m <= max_radius_m``.
    lane_width_m : float
        Lane width [m].
    """
    for field, v in (("seed", seed), ("index", index)):
        check_int(field, v, 0, 2**63 - 1, context="highway")
    if length_m is not None and not (1000.0 <= length_m <= 50000.0):
        raise ParameterError("length_m", length_m, "None or [1000, 50000] m", "highway")
    if not (100.0 <= min_radius_m <= max_radius_m <= 1.0e5):
        raise ParameterError(
            "min_radius_m", (min_radius_m, max_radius_m),
            "100 <= min_radius_m <= max_radius_m <= 1e5 m", "highway",
        )
    rng = np.random.default_rng([int(seed), int(index)])
    target = float(length_m) if length_m is not None else float(rng.uniform(2000.0, 5000.0))
    first = float(rng.uniform(200.0, 400.0))
    curves: list[tuple[float, float, float, float]] = []  # (sign, radius, clothoid, arc)
    gaps: list[float] = []
    total, psi = first, 0.0
    limit = math.radians(100.0)
    while total < target - 300.0 or len(curves) < 2:
        sign = 1.0 if rng.random() < 0.5 else -1.0
        radius = float(math.exp(rng.uniform(math.log(min_radius_m), math.log(max_radius_m))))
        lc = float(rng.uniform(60.0, 150.0))
        la = float(rng.uniform(100.0, 600.0))
        gap = float(rng.uniform(100.0, 400.0))
        turn = (la + lc) / radius
        if abs(psi + sign * turn) > limit:
            sign = -sign
        curves.append((sign, radius, lc, la))
        gaps.append(gap)
        psi += sign * turn
        total += 2 * lc + la + gap
    if len({c[0] for c in curves}) < 2:
        # Force both directions: mirror the last curve (it only reduces |heading|).
        sgn, radius, lc, la = curves[-1]
        curves[-1] = (-sgn, radius, lc, la)
    segs: list[Segment] = [Straight(first)]
    for n, ((sgn, radius, lc, la), gap) in enumerate(zip(curves, gaps)):
        k = sgn / radius
        segs += [
            Clothoid(lc, 0.0, k),
            Arc(la, radius, "left" if sgn > 0 else "right"),
            Clothoid(lc, k, 0.0),
        ]
        last = n == len(curves) - 1
        segs.append(Straight(max(200.0, target - total + gap) if last else gap))
    return Road(segs, name=f"highway-{seed}-{index}", lane_width_m=lane_width_m)


def highway_family(n: int, seed: int = 0, **kwargs: object) -> list[Road]:
    """``[highway(seed, i, **kwargs) for i in range(n)]`` (``n`` in [1, 10000])."""
    check_int("n", n, 1, 10000, context="highway_family")
    return [highway(seed, i, **kwargs) for i in range(int(n))]  # type: ignore[arg-type]


def _curve(radius_m: float, direction: str, angle_deg: float, transition_m: float,
           context: str) -> list[Segment]:
    """Clothoid 0 -> k, arc, clothoid k -> 0 turning ``angle_deg`` IN TOTAL (clothoids included)."""
    check_choice("direction", direction, ("left", "right"), context=context)
    r = check_range("radius_m", radius_m, 1.0, 1.0e5, context=context)
    lt = check_range("transition_m", transition_m, 0.0, 1.0e4, context=context)
    ang = check_range("angle_deg", angle_deg, 0.0, 360.0, low_open=True, high_open=True,
                      context=context)
    turn_cl = math.degrees(lt / r)  # two clothoids of length lt turn lt / r rad together
    arc_deg = ang - turn_cl
    if arc_deg < -1e-9:
        raise ParameterError("angle_deg", angle_deg,
                             f">= {turn_cl:.4g} deg = the turn of the two transitions "
                             f"(transition_m / radius_m) for radius_m = {r:g}", context)
    k = (1.0 if direction == "left" else -1.0) / r
    segs: list[Segment] = []
    if lt > 0.0:
        segs.append(Clothoid(lt, 0.0, k))
    if arc_deg > 1e-9:
        segs.append(Arc.from_angle(arc_deg, r, direction))
    if lt > 0.0:
        segs.append(Clothoid(lt, k, 0.0))
    return segs


def _straight(length_m: float, field: str, context: str) -> list[Segment]:
    length = check_range(field, length_m, 0.0, 1.0e5, context=context)
    return [Straight(length)] if length > 0.0 else []


def arc(
    radius_m: float = 200.0,
    direction: str = "left",
    angle_deg: float = 90.0,
    transition_m: float = 60.0,
    approach_m: float = 200.0,
    exit_m: float = 200.0,
    lane_width_m: float = 3.5,
) -> Road:
    """One curve: straight, clothoid 0 -> 1/R, arc, clothoid back to 0, straight.

    ``angle_deg`` is the TOTAL heading change, transitions included (the clothoids turn
    ``transition_m / radius_m`` rad together, the arc the rest), in (0, 360) deg; it must be at
    least the clothoids' turn. ``transition_m = 0`` gives a bare arc (curvature step).

    Parameters
    ----------
    radius_m : float
        Arc radius [m], [1, 1e5].
    direction : {"left", "right"}
    angle_deg : float
        Total heading change [deg].
    transition_m : float
        Length of each clothoid [m], >= 0.
    approach_m, exit_m : float
        Straight before and after [m], >= 0.
    lane_width_m : float
        Lane width [m].
    """
    ctx = "arc"
    segs = (_straight(approach_m, "approach_m", ctx)
            + _curve(radius_m, direction, angle_deg, transition_m, ctx)
            + _straight(exit_m, "exit_m", ctx))
    return Road(segs, name=f"arc-{direction}-R{radius_m:g}", lane_width_m=lane_width_m)


def s_bend(
    radius_m: float = 200.0,
    angle_deg: float = 45.0,
    transition_m: float = 60.0,
    direction: str = "left",
    middle_m: float = 0.0,
    approach_m: float = 150.0,
    exit_m: float = 150.0,
    lane_width_m: float = 3.5,
) -> Road:
    """Reverse curve: a curve to ``direction`` and the same curve the other way.

    Each curve is as in :func:`arc` (``angle_deg`` its total heading change), so the road ends
    parallel to its start; ``middle_m`` is a straight between the two (0: the clothoids meet
    and the curvature passes through zero, as on a reverse curve).
    """
    ctx = "s-bend"
    other = "right" if direction == "left" else "left"
    segs = (_straight(approach_m, "approach_m", ctx)
            + _curve(radius_m, direction, angle_deg, transition_m, ctx)
            + _straight(middle_m, "middle_m", ctx)
            + _curve(radius_m, other, angle_deg, transition_m, ctx)
            + _straight(exit_m, "exit_m", ctx))
    return Road(segs, name=f"s-bend-{direction}-R{radius_m:g}", lane_width_m=lane_width_m)


def _lane_change_segments(kappa: float, length_m: float) -> list[Segment]:
    q = 0.25 * length_m
    return [Clothoid(q, 0.0, kappa), Clothoid(q, kappa, 0.0), Clothoid(q, 0.0, -kappa),
            Clothoid(q, -kappa, 0.0)]


def lane_change(
    offset_m: float = 3.5,
    length_m: float = 100.0,
    approach_m: float = 150.0,
    exit_m: float = 150.0,
    lane_width_m: float = 3.5,
) -> Road:
    """Lateral shift of the lane centre by ``offset_m`` (positive to the left) over ``length_m``.

    Four clothoids of ``length_m / 4`` each (curvature 0 -> k -> 0 -> -k -> 0), so curvature is
    continuous and the road ends parallel to its start; k is solved (Brent, 1e-10 m) so that the
    exact lateral displacement equals ``offset_m``. ``length_m`` is the arc length of the
    manoeuvre [m], (0, 2000]; ``|offset_m|`` in (0, 0.2 length_m].
    """
    ctx = "lane-change"
    length = check_range("length_m", length_m, 0.0, 2000.0, low_open=True, context=ctx)
    d = check_range("offset_m", offset_m, -0.2 * length, 0.2 * length, context=ctx)
    if d == 0.0:
        raise ParameterError("offset_m", offset_m, "non-zero, |offset_m| <= 0.2 length_m", ctx)
    from scipy.optimize import brentq

    def shift(k: float) -> float:
        return Road(_lane_change_segments(k, length)).end_pose[1] - abs(d)

    q = 0.25 * length
    k0 = abs(d) / (2.0 * q * q)  # small-angle value: offset = 2 k q^2
    k = brentq(shift, 0.5 * k0, min(2.0 * k0, 0.9 * math.pi / (2.0 * q), 1.0), xtol=1e-14)
    k = math.copysign(k, d)
    segs = (_straight(approach_m, "approach_m", ctx) + _lane_change_segments(k, length)
            + _straight(exit_m, "exit_m", ctx))
    return Road(segs, name=f"lane-change-{d:g}m-{length:g}m", lane_width_m=lane_width_m)


def _xodr(path: str, road_id: str | None = None) -> Road:
    """Reference line of an OpenDRIVE road (:func:`lpvlane.road.xodr.read_xodr`)."""
    from lpvlane.road.xodr import read_xodr

    return read_xodr(path, road_id)


_REGISTRY: dict[str, Callable[..., Road]] = {
    "interchange": interchange, "highway": highway, "arc": arc, "s-bend": s_bend,
    "lane-change": lane_change, "xodr": _xodr,
}
#: Road kinds of the scenario-suite interface (``road = { kind = ..., ... }``).
ROAD_KINDS: tuple[str, ...] = tuple(_REGISTRY)
#: Valid names for :func:`get_road`.
ROAD_NAMES: tuple[str, ...] = tuple(sorted(_REGISTRY))


def road_parameters(kind: str) -> dict[str, Any]:
    """Keyword parameters of a road kind and their defaults (``inspect.Parameter.empty`` if
    required), e.g. for ``lpvlane presets``."""
    sig = inspect.signature(_REGISTRY[kind])
    return {n: p.default for n, p in sig.parameters.items()}


def _check_type(kind: str, key: str, value: Any, annotation: str, context: str) -> None:
    ann = str(annotation)
    ok = True
    if value is None:
        ok = "None" in ann
    elif "float" in ann:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif "int" in ann:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif key == "road_id":  # OpenDRIVE ids are strings; a TOML integer is accepted too
        ok = isinstance(value, (str, int)) and not isinstance(value, bool)
    elif "str" in ann:
        ok = isinstance(value, str)
    if not ok:
        raise ConfigError(f"{context}: road.{key} = {value!r} has the wrong type; "
                          f"expected {ann} (road kind {kind!r})")


def road_from_spec(spec: Mapping[str, Any], context: str = "road",
                   base_dir: str | Path | None = None) -> Road:
    """Build a road from a table ``{kind = "...", <parameters>}`` (the suite interface).

    Unknown kinds, unknown keys and wrong types raise :class:`ConfigError`, bad values
    :class:`ParameterError`, each in one line that starts with ``context``. For ``xodr`` a
    relative ``path`` is taken relative to ``base_dir`` (the suite file's folder).
    """
    if not isinstance(spec, Mapping):
        raise ConfigError(f"{context}: road must be a table {{ kind = ..., ... }}, got {spec!r}")
    kind = spec.get("kind")
    if kind not in _REGISTRY:
        raise ConfigError(f"{context}: road.kind = {kind!r} is unknown; allowed: "
                          f"{list(ROAD_KINDS)}")
    sig = inspect.signature(_REGISTRY[kind])
    kwargs = {k: v for k, v in spec.items() if k != "kind"}
    unknown = sorted(set(kwargs) - set(sig.parameters))
    if unknown:
        raise ConfigError(f"{context}: unknown road key(s) {unknown} for kind {kind!r}; "
                          f"allowed: {sorted(sig.parameters)}")
    missing = [n for n, p in sig.parameters.items()
               if p.default is inspect.Parameter.empty and n not in kwargs]
    if missing:
        raise ConfigError(f"{context}: road kind {kind!r} needs key(s) {missing}")
    for key, value in kwargs.items():
        _check_type(kind, key, value, sig.parameters[key].annotation, context)
    if kind == "xodr":
        p = Path(kwargs["path"])
        if not p.is_absolute() and base_dir is not None:
            p = Path(base_dir) / p
        kwargs["path"] = str(p)
        if kwargs.get("road_id") is not None:
            kwargs["road_id"] = str(kwargs["road_id"])
    try:
        return _REGISTRY[kind](**kwargs)
    except ParameterError as exc:
        raise ParameterError(f"road.{exc.field}", exc.value, exc.allowed, context) from None
    except ConfigError as exc:
        raise ConfigError(f"{context}: {exc}") from None


def get_road(name: str, **kwargs: object) -> Road:
    """Road preset by name (one of :data:`ROAD_NAMES`), keyword arguments passed on.

    Raises
    ------
    ParameterError
        Unknown name; the message lists the valid names.
    """
    key = name.strip().lower() if isinstance(name, str) else name
    if key not in _REGISTRY:
        raise ParameterError("name", name, f"one of {list(ROAD_NAMES)}", "get_road")
    return _REGISTRY[key](**kwargs)
