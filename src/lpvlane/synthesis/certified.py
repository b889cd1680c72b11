"""Designs with their certificates attached, and the certificate of one simulated run.

* :func:`design_certified` -- a design (:func:`lpvlane.synthesis.design.design`) with the PCA
  residual certificate (:func:`lpvlane.synthesis.residual.attach_certificates`) and the bounded
  invariant lane bound over the physical parameter set (:func:`attach_invariant`,
  :func:`physical_invariant`; the lateral-acceleration limit from :func:`roll_limited_ay`).
* :func:`run_coverage` -- the share of a run's plant theta inside the controller's certified set.
* :func:`run_invariant_check` -- the tightest stored lane bound that applies to a run, and the
  run against it.

Split out of :mod:`lpvlane.synthesis.residual` (which keeps the residual boxes, product sets
and product-set certificates these functions use).
"""

from __future__ import annotations

import numpy as np

from lpvlane.synthesis.residual import attach_certificates, coverage_of


def scheduling_of(design, reduction: dict | None):
    """``(offset, scale, U_s, vertices_eta)`` of a design's online scheduling (what
    :class:`~lpvlane.synthesis.export.OnlineController` does), all None for one gain; None when
    the gain is not affine in theta (a box polytope: multilinear coordinates)."""
    from lpvlane.lpv.polytope import Simplex, polytope_from_vertices

    k = np.asarray(design.gains, float)
    if design.vertices_eta is None or np.all(k == k[:1]):  # one gain (lti, lti-robust)
        return (None, None, None, None)
    if not isinstance(polytope_from_vertices(np.asarray(design.vertices_eta, float)), Simplex):
        return None
    extra = getattr(design, "extra", {}) or {}
    norm = extra.get("normalization") or (reduction or {}).get("normalization")
    us = extra.get("U_s") if extra.get("U_s") is not None else (reduction or {}).get("U_s")
    if norm is None or us is None:
        return None
    off, sc = ((norm.get("offset"), norm.get("scale")) if isinstance(norm, dict)
               else (norm.offset, norm.scale))  # any affine map (lqr-scheduled: a speed line)
    if off is None or sc is None:
        return None
    return (np.asarray(off, float), np.asarray(sc, float), np.asarray(us, float),
            np.asarray(design.vertices_eta, float))


def physical_invariant(A_of, gains, sched, theta: np.ndarray, e_of_speed,
                       kappa_max_1pm: float, ay_max_mps2: float | None, lookahead_m: float,
                       state_scale, speed_range_mps: tuple[float, float] | None = None,
                       speed_caps_kph: tuple[float, ...] = (), **kw):
    """Bounded invariant ellipsoid over the :class:`~lpvlane.synthesis.invariant.PhysicalSet`
    of the data (and one per speed cap below the data's top speed, ``by_speed_cap``).

    ``A_of(theta) -> (A, B)`` evaluates the model; ``sched`` is :func:`scheduling_of`'s tuple.
    Returns a :class:`~lpvlane.synthesis.invariant.BoundedInvariant` or None.
    """
    from dataclasses import replace

    from lpvlane.synthesis.invariant import (SPEED_CAP_MARGIN, PhysicalSet, affine_gains,
                                             bounded_invariant, curvature_disturbance_set,
                                             physical_pairs, physical_set)

    pset = physical_set(theta, speed_range_mps)

    def one(ps: PhysicalSet, **kw2):
        vt = ps.vertices_theta
        A, B = A_of(vt)
        k = affine_gains(gains, vt, *sched)
        pairs = physical_pairs(ps, B, sched[3] is None)
        dist = curvature_disturbance_set(e_of_speed, ps.speed_range_mps, kappa_max_1pm,
                                         lookahead_m, ay_max_mps2)
        return bounded_invariant(A, B, k, dist, lookahead_m, state_scale, set_name="physical set",
                                 parameter_set=ps, pairs=pairs, **(kw | kw2))

    main = one(pset)
    if main is None:
        return None
    caps = []
    vlo, vhi = pset.speed_range_mps
    for kph in speed_caps_kph:
        vcap = float(kph) / 3.6 * (1.0 + SPEED_CAP_MARGIN)
        if not vlo < vcap < vhi:
            continue
        # multiplier searched near the full set's (it moves little with the speed range)
        sub = one(PhysicalSet((vlo, vcap), pset.stiffness_vertices_nprad, pset.n_tangents,
                              pset.stiffness_margin_rel),
                  lam_range=(main.lam / 1.5, main.lam * 1.5), n_grid=3, n_refine=0)
        if sub is not None:
            caps.append({"speed_max_mps": vcap, "speed_cap_kph": float(kph),
                         "Pz": sub.Pz.tolist(), "lambda": sub.lam, "e_y_max_m": sub.e_y_max_m,
                         "e_yL_max_m": sub.e_yL_max_m, "e_psi_max_rad": sub.e_psi_max_rad,
                         "steer_max_rad": sub.steer_max_rad, "max_eig": sub.max_eig,
                         "n_lmis": sub.n_lmis, "solve_s": sub.solve_s})
    return replace(main, by_speed_cap=tuple(caps))


def attach_invariant(design, lpv, theta: np.ndarray | None, kappa_max_1pm: float,
                     ay_max_mps2: float | None, speed_range_mps: tuple[float, float] | None = None,
                     *, reduction: dict | None = None,
                     speed_caps_kph: tuple[float, ...] | None = None):
    """Bounded-disturbance invariant ellipsoid of smallest |e_y| for a design (analysis LMI).

    Over the physical set of the data (:func:`physical_invariant`: speed range, stiffness
    parallelogram, eta in the simplex) whenever the scheduled gain is affine in theta (simplex
    polytope or one gain); otherwise over the certified product set when
    :func:`attach_certificates` found one, else over the design's own vertices (``set_name``
    says which). The disturbance set is built from the model's B_phi
    (:func:`lpvlane.synthesis.invariant.curvature_disturbance_set`) with the data's speed range
    (or ``speed_range_mps``), ``kappa_max_1pm`` and, when given, the roll-limited lateral
    acceleration ``ay_max_mps2``. ``speed_caps_kph`` (default
    :data:`~lpvlane.synthesis.invariant.DEFAULT_SPEED_CAPS_KPH`) adds one ellipsoid per cap.
    Stored as ``design.extra["bounded_invariant"]`` (None if infeasible); lpv-full (32
    vertices, 528 pair LMIs per disturbance vertex) is skipped (too slow for the default run).
    """
    from lpvlane.synthesis.invariant import (DEFAULT_SPEED_CAPS_KPH, bounded_invariant,
                                             curvature_disturbance_set)

    if design.kind.startswith("lpv-full") or theta is None:
        return None
    th = np.atleast_2d(np.asarray(theta, float))
    vr = speed_range_mps or (float(th[:, 0].min()), float(th[:, 0].max()))
    lk = float(lpv.meta.get("lookahead_m", 10.0))

    def e_of_speed(v: float) -> np.ndarray:
        t = np.zeros(lpv.n_params)
        t[0] = v
        return lpv.evaluate(t)[2]

    sched = scheduling_of(design, reduction)
    if sched is not None and th.shape[1] == 5:
        caps = DEFAULT_SPEED_CAPS_KPH if speed_caps_kph is None else speed_caps_kph
        inv = physical_invariant(lambda vt: lpv.evaluate(vt)[:2], design.gains, sched, th,
                                 e_of_speed, kappa_max_1pm, ay_max_mps2, lk,
                                 design.settings.state_scale, vr, caps, lam_range=(0.3, 3.0),
                                 n_grid=3, n_refine=1)
        if inv is not None:
            design.extra["bounded_invariant"] = inv
            return inv
    dist = curvature_disturbance_set(e_of_speed, vr, kappa_max_1pm, lk, ay_max_mps2)
    ps = design.extra.get("product_set")
    if ps is not None:
        A, B, _ = lpv.evaluate(ps.vertices_theta)
        gi, pairs, name = ps.gain_index, ps.pairs, "residual product set"
    else:
        A, B, _ = lpv.evaluate(design.vertices_theta)
        gi, pairs, name = None, None, "design vertices only"
    inv = bounded_invariant(A, B, design.gains, dist, lk, design.settings.state_scale,
                            gain_index=gi, pairs=pairs, set_name=name)
    design.extra["bounded_invariant"] = inv
    return inv


#: Factor on the roll-limited lateral acceleration in the disturbance set: the speed
#: controller tracks the roll-limited profile with a small lag (measured on the interchange:
#: max V^2 |kappa| 1.2 % above the steady-state bound).
AY_TRACKING_FACTOR: float = 1.05


def roll_limited_ay(vehicle, roll_max_rad: float) -> float:
    """The lateral acceleration the roll-limited speed profile allows, ``V^2 / R`` at the
    paper's bound (independent of R), times :data:`AY_TRACKING_FACTOR` [m/s^2]."""
    from lpvlane.vehicle.roll import roll_limited_speed_mps

    r = 100.0
    return AY_TRACKING_FACTOR * float(roll_limited_speed_mps(vehicle, r, roll_max_rad)) ** 2 / r


def design_certified(kind: str, reduction: dict, lpv, settings, theta: np.ndarray | None,
                     kappa_max_1pm: float | None, ay_max_mps2: float | None = None,
                     with_alpha_max: bool = True, invariant: bool = True):
    """Every design kind (:data:`lpvlane.synthesis.design.DESIGN_KINDS`) with the certificates of
    this module attached: the residual product-set certificate and coverage
    (:func:`attach_certificates`) and the bounded invariant ellipsoid
    (:func:`attach_invariant`). What ``lpvlane design`` and ``reproduce`` call."""
    from lpvlane.synthesis.design import DEFAULT_KAPPA_MAX
    from lpvlane.synthesis.design import design as _design

    km = DEFAULT_KAPPA_MAX if kappa_max_1pm is None else kappa_max_1pm
    d = _design(kind, reduction, lpv, settings, theta, km, with_alpha_max)
    attach_certificates(d, reduction, lpv, theta)
    if not d.certified:
        from lpvlane.errors import CertificateError

        raise CertificateError(f"{kind}: the numpy re-check of the synthesis constraints "
                               f"fails: {'; '.join(d.certificate.reasons)}")
    if invariant and d.certified:
        attach_invariant(d, lpv, theta, km, ay_max_mps2, reduction=reduction)
    return d


def run_coverage(controller, res) -> dict:
    """Certified coverage of one run: the fraction of its samples whose *plant* theta
    (``theta_from(vx_mps, cf_axle_nprad, cr_axle_nprad)``, the model the certificate must
    cover) lies in the controller's certified set (:func:`coverage_of`).

    Returns ``{"coverage": fraction, "left_certified_set": bool, "certified_set": text}``;
    ``res`` is a :class:`~lpvlane.plant.SimResult` (or a mapping with those columns).
    """
    from lpvlane.synthesis.export import read_controller_json
    from lpvlane.vehicle.lateral import theta_from

    data = read_controller_json(getattr(controller, "data", controller))
    vx = np.asarray(res["vx_mps"], float)
    ok = vx > 0
    th = theta_from(vx[ok], np.asarray(res["cf_axle_nprad"], float)[ok],
                    np.asarray(res["cr_axle_nprad"], float)[ok])
    cov = coverage_of(data, th) if th.shape[0] else float("nan")
    frac = cov * th.shape[0] / max(vx.size, 1) if np.isfinite(cov) else cov
    kind = ("residual product set" if data.get("residual") else
            "design point" if data.get("U_s") is None else "eta polytope at zeta = 0")
    return {"coverage": float(frac), "left_certified_set": bool(not frac >= 1.0),
            "certified_set": kind}


def _one_gain(gains) -> bool:
    k = np.asarray(gains, float)
    return bool(np.all(k == k[:1]))


def run_invariant_check(controller, res) -> dict:
    """The certified lane bound that applies to one run, and the run against it.

    The run is *inside the invariant's set* when every sample's plant theta (``vx_mps``,
    ``cf_axle_nprad``, ``cr_axle_nprad``) is in the parameter set (physical set with eta in the
    simplex, or the residual product set), every ``(vx_mps, kappa_road_1pm)`` is in the
    disturbance set, and the first state is inside the ellipsoid. The bound is the tightest
    stored ellipsoid (main or ``by_speed_cap``) whose set contains the run.

    Returns ``{"ey_bound_m", "eyl_bound_m", "steer_bound_rad", "speed_cap_kph", "in_set",
    "why_outside", "ey_sim_max_m", "eyl_sim_max_m", "steer_sim_max_rad", "exceeded",
    "ey_bound_over_sim"}`` (bounds None without a bounded invariant).
    """
    from lpvlane.synthesis.export import read_controller_json
    from lpvlane.synthesis.invariant import (PhysicalSet, disturbance_in_set, eta_in_simplex,
                                             lookahead_transform)
    from lpvlane.vehicle.lateral import theta_from

    data = read_controller_json(getattr(controller, "data", controller))
    inv = data.get("invariant") or {}
    col = {k: np.asarray(res[k], float) for k in ("vx_mps", "cf_axle_nprad", "cr_axle_nprad",
                                                   "kappa_road_1pm", "e_y_m", "e_yL_m",
                                                   "steer_rad")}
    out = {"ey_sim_max_m": float(np.max(np.abs(col["e_y_m"]))),
           "eyl_sim_max_m": float(np.max(np.abs(col["e_yL_m"]))),
           "steer_sim_max_rad": float(np.max(np.abs(col["steer_rad"]))),
           "ey_bound_m": None, "eyl_bound_m": None, "steer_bound_rad": None,
           "speed_cap_kph": None, "in_set": False, "why_outside": [], "exceeded": None,
           "ey_bound_over_sim": None}
    if "lambda" not in inv:
        out["why_outside"].append("no bounded-disturbance invariant")
        return out
    veh = data["vehicle"]
    lk = float(veh["lookahead_m"])
    vx = col["vx_mps"]
    if np.any(vx <= 0):
        out["why_outside"].append("speed <= 0")
        return out
    th = theta_from(vx, col["cf_axle_nprad"], col["cr_axle_nprad"])
    entries = [(inv, tuple(inv["speed_range_mps"]), None)]
    if inv.get("vertex_set") == "physical set":
        pset = PhysicalSet.from_dict(inv["parameter_set"])
        norm = data.get("normalization") or {}
        if not _one_gain(data["gains"]) and not np.all(eta_in_simplex(
                th, norm.get("offset"), norm.get("scale"), data.get("U_s"),
                data["polytope"]["vertices_eta"])):
            out["why_outside"].append("eta leaves the simplex")
        # speed: checked per ellipsoid below (each has its own range)
        th_v = np.column_stack([np.clip(vx, *pset.speed_range_mps), th[:, 1:]])
        if not np.all(pset.contains(th_v)):
            out["why_outside"].append("axle stiffness outside the physical set")
        entries += [(c, (pset.speed_range_mps[0], float(c["speed_max_mps"])), c["speed_cap_kph"])
                    for c in inv.get("by_speed_cap") or []]
    elif inv.get("vertex_set") == "residual product set":
        if not coverage_of(data, th) >= 1.0:
            out["why_outside"].append("theta leaves the residual product set")
    else:
        out["why_outside"].append(f"invariant over '{inv.get('vertex_set')}' only")
    km = float(inv["kappa_max_1pm"])
    ay = None if inv.get("ay_max_mps2") is None else float(inv["ay_max_mps2"])
    x0 = np.array([np.asarray(res[k], float)[0] for k in ("e_yL_m", "de_y_mps", "e_psi_rad",
                                                          "yaw_rate_radps")])
    z0 = lookahead_transform(lk) @ x0 + np.array([0.5 * lk**2 * col["kappa_road_1pm"][0], 0, 0,
                                                  0])
    best = None
    for entry, vr, cap in entries:
        pz = np.asarray(entry["Pz"], float).reshape(4, 4)
        ok = bool(np.all(disturbance_in_set(vx, col["kappa_road_1pm"], vr, km, ay))) and float(
            z0 @ pz @ z0) <= 1.0
        if ok and (best is None or entry["e_y_max_m"] < best[0]["e_y_max_m"]):
            best = (entry, cap)
    if best is None:
        out["why_outside"].append("speed, curvature or initial state outside every "
                                  "disturbance set")
        best = (inv, None)
    entry, cap = best
    out.update(ey_bound_m=float(entry["e_y_max_m"]), eyl_bound_m=float(entry["e_yL_max_m"]),
               steer_bound_rad=float(entry["steer_max_rad"]), speed_cap_kph=cap)
    out["in_set"] = not out["why_outside"]
    out["exceeded"] = bool(out["ey_sim_max_m"] > out["ey_bound_m"]
                           or out["eyl_sim_max_m"] > out["eyl_bound_m"]
                           or out["steer_sim_max_rad"] > out["steer_bound_rad"])
    out["ey_bound_over_sim"] = out["ey_bound_m"] / max(out["ey_sim_max_m"], 1e-300)
    return out
