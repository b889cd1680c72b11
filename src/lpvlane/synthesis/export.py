"""controller.json: writer (atomic), loader (online controller) and numpy-only re-verification.

The schema ``lpvlane.controller/2`` (``/1`` files are read too) is documented in
``docs/synthesis.md``. The file holds everything needed to run and to re-verify the controller
without lpvlane's internals: the vehicle numbers, conventions, theta normalisation, U_s, the
polytope (in eta and theta), the vertex models, the gains, P, tau, alpha, gamma, the state
scaling D of the perturbation norm, the certificate numbers and (/2) the certified residual
product set, the certified coverage, the witness samples and the bounded invariant ellipsoid.

:func:`verify_controller_json` trusts none of the file's own verdicts or tolerances: it rebuilds
every model from the five vehicle numbers (:func:`model_from_numbers`, formulas below) and runs
the registered numpy re-checks (:data:`RECHECKS`; other certificate kinds add theirs with
:func:`register_recheck`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover - annotations only (no import cycle)
    from lpvlane.synthesis.design import Design
    from lpvlane.vehicle.params import VehicleParams

import numpy as np

from lpvlane.conventions import CONVENTIONS_TEXT, STATE_ORDER, THETA_NAMES
from lpvlane.atomic import atomic_write_text
from lpvlane.errors import CertificateError, ConfigError, LpvlaneError
from lpvlane.synthesis.delay import verify_delay_margin as _delay_check
from lpvlane.synthesis.hinf import verify_l2_gain as _l2_check
from lpvlane.synthesis.certificate import CertificateReport, certify
from lpvlane.lpv.membership import Membership
from lpvlane.lpv.polytope import polytope_from_vertices


def model_from_numbers(vehicle: dict, theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """(A, B, B_phi) of the lane-keeping error model from the five vehicle numbers and theta.

    Written out here (not imported) so that a controller.json can be checked against the
    model it claims: ``A[0] = [0, 1, 0, L]``, ``A[1] = [0, -(t3+t5)/m, (t2+t4)/m,
    (-lf t3 + lr t5)/m]``, ``A[2] = [0, 0, 0, 1]``, ``A[3] = [0, (-lf t3 + lr t5)/Iz,
    (lf t2 - lr t4)/Iz, -(lf^2 t3 + lr^2 t5)/Iz]``, ``B = [0, t2/m, 0, lf t2/Iz]``,
    ``B_phi = [[0, V], [-V, 0], [-1, 0], [0, 0]]``.
    """
    m, iz = vehicle["mass_kg"], vehicle["yaw_inertia_kgm2"]
    lf, lr, lk = vehicle["lf_m"], vehicle["lr_m"], vehicle["lookahead_m"]
    t1, t2, t3, t4, t5 = (float(v) for v in theta)
    a = np.array([[0.0, 1.0, 0.0, lk],
                  [0.0, -(t3 + t5) / m, (t2 + t4) / m, (-lf * t3 + lr * t5) / m],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, (-lf * t3 + lr * t5) / iz, (lf * t2 - lr * t4) / iz,
                   -(lf**2 * t3 + lr**2 * t5) / iz]])
    b = np.array([[0.0], [t2 / m], [0.0], [lf * t2 / iz]])
    e = np.array([[0.0, t1], [-t1, 0.0], [-1.0, 0.0], [0.0, 0.0]])
    return a, b, e


def _lst(x: Any) -> Any:
    if x is None:
        return None
    return np.asarray(x, float).tolist()


SCHEMA = "lpvlane.controller/2"
#: Schemas :func:`read_controller_json` accepts (/1 files have no residual, coverage or
#: bounded-invariant entries; they are re-verified with the same physics checks).
SCHEMAS_READ: tuple[str, ...] = ("lpvlane.controller/1", "lpvlane.controller/2")

#: The library's own tolerances of the re-verification (never taken from the file).
VERIFY_MARGIN: float = 1e-10          # max eig Phi <= -VERIFY_MARGIN (P scaled to norm 1)
VERIFY_MIN_EIG_P: float = 1e-10       # lambda_min(P) / lambda_max(P)
VERIFY_MODEL_RTOL: float = 1e-9       # stored vertex models against the physics
VERIFY_VERTEX_RTOL: float = 1e-9      # vertices_theta against N^-1(U_s eta_v) (times scale)
#: Physical ranges of the five vehicle numbers of the lateral model (SI units).
VEHICLE_RANGES: dict[str, tuple[float, float]] = {
    "mass_kg": (50.0, 1e5), "yaw_inertia_kgm2": (10.0, 1e7), "lf_m": (0.05, 20.0),
    "lr_m": (0.05, 20.0), "lookahead_m": (0.0, 200.0)}


def _vehicle_numbers(vehicle: Any) -> dict:
    return {"name": getattr(vehicle, "name", ""), "mass_kg": vehicle.mass_kg,
            "yaw_inertia_kgm2": vehicle.yaw_inertia_kgm2, "lf_m": vehicle.lf_m,
            "lr_m": vehicle.lr_m, "lookahead_m": vehicle.lookahead_m}


def controller_dict(design: "Design", vehicle: "VehicleParams", reduction: dict | None = None,
                    theta_data: np.ndarray | None = None) -> dict:
    """The controller.json content (schema ``lpvlane.controller/2``) of a Design.

    Entries from :func:`lpvlane.synthesis.residual.attach_certificates` (``design.extra``)
    become ``residual`` (the certified product set), ``certificate.coverage_collected``,
    ``certificate.residual``, ``certificate.constraints``, ``invariant`` (the bounded-disturbance
    ellipsoid when computed; the decay-based one then moves to ``invariant_decay``) and
    ``data.witnesses`` (the data rows at the extremes of eta and zeta, given ``theta_data``).
    """
    s = design.settings
    a, b, e = [], [], []
    veh = _vehicle_numbers(vehicle)
    for vt in design.vertices_theta:
        ai, bi, ei = model_from_numbers(veh, vt)
        a.append(ai.tolist())
        b.append(bi.tolist())
        e.append(ei.tolist())
    lti = design.kind == "lti"
    norm = (reduction or {}).get("normalization") or {}
    norm = (getattr(design, "extra", {}) or {}).get("normalization", norm)  # lqr-scheduled
    if design.kind in ("lpv-full", "lpv-full-robust"):
        us = np.eye(len(THETA_NAMES)).tolist()
    elif (getattr(design, "extra", {}) or {}).get("U_s") is not None:
        us = design.extra["U_s"]  # lti-robust, lqr-scheduled (synthesis.baselines)
    elif not lti:
        us = (reduction or {}).get("U_s")
    else:
        us = None
    rep: CertificateReport = design.certificate
    extra = getattr(design, "extra", {}) or {}
    cert = {"max_eig_phi": rep.max_eig_phi, "min_eig_P": rep.min_eig_P,
            "gamma_required": design.gamma_required,
            "gamma_holds": design.gamma_holds, "certified": rep.certified,
            "margin": s.certificate_margin,
            "closed_loop_max_real": rep.closed_loop_max_real,
            "paper_gamma_check": "gamma_required <= gamma (the paper's norm-bounded PCA-error "
                                 "assumption), reported as the paper's; not the default "
                                 "robustness statement when 'residual' is present"}
    if "constraints" in extra:
        cert["constraints"] = extra["constraints"]
    if "coverage_collected" in extra:
        cert["coverage_collected"] = extra["coverage_collected"]
    ps = extra.get("product_set")
    rres = extra.get("residual_report")
    if ps is not None and rres is not None:
        cert["residual"] = {"max_eig_phi": rres.max_eig_phi, "certified": rres.certified,
                            "worst_pair": list(rres.worst_pair),
                            "n_product_vertices": ps.n_vertices, "lmi_count": ps.lmi_count,
                            "margin_rel": ps.residual.margin_rel}
    inv = design.invariant.as_dict() if design.invariant is not None else None
    binv = extra.get("bounded_invariant")
    data_entry = {"n_samples": design.n_samples, "outside_count": design.outside_count}
    if ps is not None:
        from lpvlane.synthesis.residual import witness_samples

        wit = (witness_samples(ps, np.atleast_2d(theta_data)) if theta_data is not None
               else extra.get("witnesses"))
        if wit is not None:
            data_entry["witnesses"] = np.asarray(wit, float).tolist()
    out = {
        "schema": SCHEMA,
        "design": design.kind,
        "vehicle": veh,
        "state_order": list(STATE_ORDER),
        "conventions": CONVENTIONS_TEXT,
        "theta_names": list(THETA_NAMES),
        "normalization": None if lti else {"method": norm.get("method"),
                                           "offset": _lst(norm.get("offset")),
                                           "scale": _lst(norm.get("scale"))},
        "U_s": us,
        "polytope": {"type": design.polytope_type,
                     "vertices_eta": None if design.vertices_eta is None
                     else _lst(design.vertices_eta),
                     "vertices_theta": _lst(design.vertices_theta)},
        "vertex_models": [{"A": ai, "B": bi, "B_phi": ei} for ai, bi, ei in zip(a, b, e)],
        "gains": [np.asarray(k, float).reshape(1, -1).tolist() for k in design.gains],
        "P": _lst(design.P),
        "tau": design.tau,
        "alpha": design.alpha,
        "gamma": design.gamma,
        "state_scale": list(s.state_scale),
        "gamma_norm": "||D^-1 g|| <= gamma ||D^-1 x||, D = diag(state_scale)",
        "objective": design.objective,
        "alpha_max": design.alpha_max,
        "certificate": cert,
        "invariant": binv.as_dict() if binv is not None else inv,
        "data": data_entry,
        "timings": {"compile_s": design.compile_s, "solve_s": design.solve_s,
                    "lmi_count": design.lmi_count, "n_vertices": design.n_vertices,
                    "solver": design.solver, "status": design.status},
        "settings": s.to_dict(),
    }
    if binv is not None:
        out["invariant_decay"] = inv
    if ps is not None:
        out["residual"] = ps.to_dict()
    if extra.get("delay_margin") is not None:  # issue #10 (synthesis.delay)
        out["delay_margin"] = extra["delay_margin"]
    if extra.get("l2_gain") is not None:  # issue #10 (synthesis.hinf)
        out["l2_gain"] = extra["l2_gain"]
    if extra.get("feedforward") is not None:  # the design's own feed-forward reference
        out["feedforward"] = extra["feedforward"]
    if extra.get("gain_blend") is not None:  # gentle-road gains (synthesis.share_floor)
        out["gain_blend"] = extra["gain_blend"]
    elif (extra.get("gain_blend_status") or {}).get("status"):
        # why a design that computes gentle gains runs without them (e.g. the residual
        # certificate's P does not certify them): the reason stays in the file
        out["gain_blend_status"] = {"applied": False,
                                    "status": str(extra["gain_blend_status"]["status"])}
    if extra.get("yaw_gain_shaping") is not None:  # synthesis.yaw_shaping (record only)
        out["yaw_gain_shaping"] = extra["yaw_gain_shaping"]
    if extra.get("yaw_observer") is not None:  # the design's yaw-rate observer (control/)
        out["yaw_observer"] = extra["yaw_observer"]
    sps, srep = extra.get("stiffness_set"), extra.get("stiffness_report")
    if sps is not None and srep is not None:  # issue #10: stiffness-uncertainty product set
        out["stiffness_uncertainty"] = dict(sps.to_dict(), max_eig_phi=srep.max_eig_phi,
                                            certified=srep.certified)
    return out


def write_controller_json(data: dict, path: str | Path) -> Path:
    """Write atomically (lpvlane.atomic: temporary file in the same folder, then rename)."""
    return atomic_write_text(path, json.dumps(data, indent=1, allow_nan=True))


def read_controller_json(path_or_dict: str | Path | dict) -> dict:
    """Read and check the schema tag (/1 or /2) and the structure (keys, types, shapes)."""
    from lpvlane.synthesis.controller_schema import check_controller_dict
    from lpvlane.validation import read_json

    if isinstance(path_or_dict, dict):
        data, ctx = path_or_dict, "controller"
    else:
        data, ctx = read_json(path_or_dict, "controller", allow_nan=True), str(path_or_dict)
    if data.get("schema") not in SCHEMAS_READ:
        raise ConfigError(f"{ctx}: schema = {data.get('schema')!r:.60}; allowed: one of "
                          f"{list(SCHEMAS_READ)} (a file written by `lpvlane design`)")
    # keys, types, shapes, finite numbers (one line naming the key)
    return check_controller_dict(data, ctx)


# ----------------------------------------------------------------------------- re-verification
class VerifyContext:
    """What the re-checks share: the file, its physics-rebuilt vertex models and the report.

    Attributes
    ----------
    data : dict
        The controller.json mapping (structurally checked).
    vehicle : dict
        The five vehicle numbers (range-checked).
    A, B, E : arrays (N, 4, 4), (N, 4, 1), (N, 4, 2)
        Vertex models rebuilt from the vehicle numbers and ``vertices_theta``.
    gains, P : (N, 1, 4), (4, 4)
    state_scale : (4,) D
    product_set : ProductSet or None
        The certified residual product set, once :func:`_check_residual` has rebuilt it.
    """

    def __init__(self, data: dict) -> None:
        self.data = data
        self.vehicle = data["vehicle"]
        self.gains = np.array(data["gains"], float).reshape(len(data["gains"]), 1, -1)
        self.P = np.array(data["P"], float)
        ss = data.get("state_scale")
        self.state_scale = np.ones(4) if ss is None else np.asarray(ss, float)
        self.vertices_theta = np.asarray(data["polytope"]["vertices_theta"], float)
        self.A = self.B = self.E = None
        self.product_set = None

    def models(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, B_phi) from the vehicle numbers at every row of theta (N, 5)."""
        mats = [model_from_numbers(self.vehicle, t) for t in np.atleast_2d(theta)]
        return tuple(np.array([m[i] for m in mats]) for i in range(3))  # type: ignore


#: Registered re-checks, run in order: ``(name, fn(ctx, rep) -> list of reasons)``. A check
#: runs only when its key is in the file (None: always). Other certificate kinds add theirs
#: with :func:`register_recheck`.
RECHECKS: list[tuple[str, str | None, Any]] = []


def register_recheck(name: str, key: str | None, fn: Any) -> None:
    """Add a numpy re-check ``fn(ctx: VerifyContext, rep: CertificateReport) -> list[str]``
    (reasons it fails; empty when it holds) for files that have the top-level ``key`` (None:
    every file). Re-registering a name replaces it."""
    RECHECKS[:] = [r for r in RECHECKS if r[0] != name]
    RECHECKS.append((name, key, fn))


def _check_vehicle(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    out = []
    for key, (lo, hi) in VEHICLE_RANGES.items():
        v = ctx.vehicle.get(key)
        if not isinstance(v, (int, float)) or not lo <= float(v) <= hi:
            out.append(f"vehicle.{key} = {v!r}; allowed: [{lo:g}, {hi:g}]")
    return out


def _check_scalars(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    d = ctx.data
    out = []
    if not float(d["alpha"]) > 0:
        out.append(f"alpha = {d['alpha']!r}; allowed: > 0 (a decay rate)")
    if not float(d["gamma"]) >= 0:
        out.append(f"gamma = {d['gamma']!r}; allowed: >= 0")
    if not float(d["tau"]) > 0:
        out.append(f"tau = {d['tau']!r}; allowed: > 0")
    if np.any(ctx.state_scale <= 0):
        out.append("state_scale has entries <= 0")
    return out


def _check_vertex_set(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """Non-empty vertex set consistent with vertices_eta, normalization and U_s; the design
    kind's structure (lti: one point; lpv-full: U_s = I; reduced: orthonormal U_s)."""
    from lpvlane.synthesis.residual import BASIS_TOL

    d = ctx.data
    vt = ctx.vertices_theta
    out = []
    if vt.ndim != 2 or vt.shape[0] < 1 or vt.shape[1] != len(THETA_NAMES):
        return [f"polytope.vertices_theta has shape {vt.shape}; allowed: (N >= 1, "
                f"{len(THETA_NAMES)})"]
    if ctx.gains.shape[0] != vt.shape[0]:
        out.append(f"{ctx.gains.shape[0]} gains for {vt.shape[0]} vertices")
    if vt[:, 0].min() <= 0:
        out.append(f"vertex speed theta_1 = {vt[:, 0].min():.4g}; allowed: > 0 m/s")
    kind = d["design"]
    norm, us = d.get("normalization"), d.get("U_s")
    if us is None or kind == "lti":
        # unscheduled (lti): one vertex, one gain
        if vt.shape[0] != 1 or us is not None:
            out.append(f"{kind}: unscheduled (no U_s) allows exactly one vertex")
        return out
    if norm is None or d["polytope"].get("vertices_eta") is None:
        return out + [f"{kind}: normalization and polytope.vertices_eta are required with U_s"]
    off, sc = np.asarray(norm["offset"], float), np.asarray(norm["scale"], float)
    u_s = np.asarray(us, float)
    ve = np.asarray(d["polytope"]["vertices_eta"], float)
    l, m = u_s.shape
    if np.abs(u_s.T @ u_s - np.eye(m)).max() > BASIS_TOL:
        out.append("U_s columns are not orthonormal")
    if kind.startswith("lpv-full") and not np.allclose(u_s, np.eye(l), atol=BASIS_TOL):
        out.append("lpv-full: U_s must be the identity")
    rebuilt = off + sc * (ve @ u_s.T)
    err = np.abs(rebuilt - vt) / sc
    if err.max() > VERIFY_VERTEX_RTOL * max(1.0, float(np.abs(ve).max())):
        out.append(f"vertices_theta differ from N^-1(U_s vertices_eta) by {err.max():.3g} "
                   "(normalised units): vertices_eta, normalization or U_s do not belong to "
                   "these vertices")
    try:
        polytope_from_vertices(ve)
    except Exception as exc:  # noqa: BLE001 - any malformed polytope is a failed check
        out.append(f"polytope.vertices_eta: {exc}")
    return out


def _check_models(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """Rebuild the vertex models from the vehicle numbers; the stored ones must match."""
    a, b, e = ctx.models(ctx.vertices_theta)
    ctx.A, ctx.B, ctx.E = a, b, e
    out = []
    for i, vm in enumerate(ctx.data["vertex_models"]):
        if i >= a.shape[0] or not (
                np.allclose(np.asarray(vm["A"], float), a[i], rtol=VERIFY_MODEL_RTOL, atol=1e-12)
                and np.allclose(np.asarray(vm["B"], float), b[i], rtol=VERIFY_MODEL_RTOL,
                                atol=1e-12)):
            out.append(f"vertex model {i} differs from the vehicle numbers")
    return out


def _check_lmis(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """The paper's Phi conditions with the physics models and the library's tolerances."""
    d = ctx.data
    r = certify(ctx.A, ctx.B, ctx.gains, ctx.P, float(d["tau"]), float(d["alpha"]),
                float(d["gamma"]), state_scale=ctx.state_scale, margin=VERIFY_MARGIN,
                min_eig_p=VERIFY_MIN_EIG_P)
    for f in ("max_eig_phi", "worst_pair", "min_eig_P", "closed_loop_max_real", "gamma",
              "alpha", "tau", "pair_max_eig"):
        setattr(rep, f, getattr(r, f))
    return list(r.reasons)


def _check_constraints(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """Gain bound and initial set, with the bound the file claims (validated range)."""
    from lpvlane.synthesis.certificate import check_constraints

    gb = (ctx.data.get("settings") or {}).get("gain_bound_rad")
    if gb is not None and (not isinstance(gb, (int, float)) or not 0 < float(gb) <= 1.5):
        return [f"settings.gain_bound_rad = {gb!r}; allowed: (0, 1.5] rad or null"]
    nums, reasons = check_constraints(ctx.P, ctx.gains, ctx.state_scale,
                                      None if gb is None else float(gb))
    rep.constraints = nums  # type: ignore[attr-defined]
    return reasons


def _check_residual(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """The product-set certificate: basis, box against its data range and margin, witnesses
    inside, Phi conditions at every product vertex rebuilt from physics, claimed coverage."""
    from lpvlane.synthesis.residual import (INSIDE_TOL, MARGIN_ABS, certify_product,
                                            product_set_from_controller)

    d = ctx.data
    try:
        ps = product_set_from_controller(d)
    except Exception as exc:  # noqa: BLE001 - malformed residual entry fails the check
        return [f"residual: {exc}"]
    if ps is None:
        return ["residual: needs normalization and U_s"]
    box = ps.residual
    out = []
    need_lo = box.data_lower - box.margin_rel * (box.data_upper - box.data_lower) - MARGIN_ABS
    need_hi = box.data_upper + box.margin_rel * (box.data_upper - box.data_lower) + MARGIN_ABS
    slack = 1e-9 * (1.0 + np.abs(need_lo) + np.abs(need_hi))
    if np.any(box.lower > need_lo + slack) or np.any(box.upper < need_hi - slack):
        out.append("residual box is smaller than its data range plus the stated margin")
    wit = (d.get("data") or {}).get("witnesses")
    cov = (d.get("certificate") or {}).get("coverage_collected")
    if wit is None:
        if cov is not None:
            out.append("certificate.coverage_collected is claimed without data.witnesses")
    else:
        w = np.atleast_2d(np.asarray(wit, float))
        if w.ndim != 2 or w.shape[1] != ps.l or not np.all(np.isfinite(w)):
            out.append("data.witnesses: allowed an (n, 5) array of finite numbers")
        else:
            eta, zeta = ps.split(w)
            if not np.all(box.data_lower - slack <= zeta.min(axis=0)) or not np.all(
                    zeta.max(axis=0) <= box.data_upper + slack):
                out.append("data.witnesses lie outside the stated residual data range")
            if not np.all(ps.inside(w, INSIDE_TOL)):
                out.append(f"{int(np.sum(~ps.inside(w, INSIDE_TOL)))} of {w.shape[0]} witness "
                           "samples lie outside the certified set")
    a, b, _ = ctx.models(ps.vertices_theta)
    r = certify_product(ps, a, b, ctx.gains, ctx.P, float(d["tau"]), float(d["alpha"]),
                        float(d["gamma"]), state_scale=ctx.state_scale, margin=VERIFY_MARGIN,
                        min_eig_p=VERIFY_MIN_EIG_P)
    rep.residual_max_eig_phi = r.max_eig_phi  # type: ignore[attr-defined]
    out += [f"residual product set: {x}" for x in r.reasons]
    if not out:
        ctx.product_set = ps
    return out


def _check_invariant(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """Bounded-disturbance invariant ellipsoid: disturbance set rebuilt from the vehicle
    numbers and the stated (speed range, kappa_max, a_y max); invariance LMIs in numpy over the
    certified set (product set if present and certified, else the vertices); the stated bounds
    are at least those implied by the stored Pz."""
    from lpvlane.synthesis.invariant import curvature_disturbance_set

    inv = ctx.data.get("invariant")
    if not isinstance(inv, dict) or "lambda" not in inv:
        return []  # decay-based bound (schema /1): informative only
    try:
        pz = np.asarray(inv["Pz"], float).reshape(4, 4)
        lam = float(inv["lambda"])
        vr = tuple(float(v) for v in inv["speed_range_mps"])
        km = float(inv["kappa_max_1pm"])
        ay = None if inv.get("ay_max_mps2") is None else float(inv["ay_max_mps2"])
        lk = float(ctx.vehicle["lookahead_m"])
        dist = curvature_disturbance_set(
            lambda v: model_from_numbers(ctx.vehicle, [v, 1.0, 1.0, 1.0, 1.0])[2], vr, km, lk,
            ay)
    except Exception as exc:  # noqa: BLE001 - malformed entry fails the check
        return [f"invariant: {exc}"]
    ps = ctx.product_set
    if inv.get("vertex_set") == "physical set":
        return _check_physical_invariant(ctx, inv, pz, lam, vr, km, lk, ay)
    if inv.get("vertex_set") == "residual product set":
        if ps is None:
            return ["invariant claims the residual product set, which is not certified"]
        a, b, _ = ctx.models(ps.vertices_theta)
        gi, pairs = ps.gain_index, ps.pairs
    else:
        a, b, gi, pairs = ctx.A, ctx.B, None, None
    return _invariant_reasons("invariant", inv, a, b, ctx.gains, pz, lam, dist, lk,
                              ctx.state_scale, gi, pairs)


def _invariant_reasons(name: str, inv: dict, a, b, gains, pz, lam, dist, lk, state_scale,
                       gi=None, pairs=None) -> list[str]:
    """The invariance LMIs of one stored ellipsoid and its stated bounds, in numpy."""
    from lpvlane.synthesis.invariant import INVARIANT_TOL, _output_bounds, check_bounded_invariant

    if not lam > 0:
        return [f"{name}.lambda = {lam!r}; allowed: > 0"]
    mx = check_bounded_invariant(a, b, gains, pz, lam, dist, lk, state_scale, gi, pairs)
    out = []
    if not mx <= INVARIANT_TOL:
        out.append(f"{name} LMIs fail: max eig {mx:.3e} > {INVARIANT_TOL:g}")
    try:
        qz = np.linalg.inv(0.5 * (pz + pz.T))
    except np.linalg.LinAlgError:
        return out + [f"{name}.Pz is singular"]
    for key, val in _output_bounds(qz, gains, dist, lk).items():
        if not float(inv.get(key, -1.0)) >= val * (1.0 - 1e-9):
            out.append(f"{name}.{key} = {inv.get(key)!r} below the bound of its own Pz "
                       f"({val:.6g})")
    return out


def _check_physical_invariant(ctx: VerifyContext, inv: dict, pz, lam, vr, km, lk, ay
                              ) -> list[str]:
    """Physical-set ellipsoid (and every ``by_speed_cap`` entry): vertices rebuilt from the
    stated speed range and stiffness polygon, models from the vehicle numbers, the gains as
    the affine map of the stored simplex (or the one gain), then the LMIs and bounds."""
    from lpvlane.synthesis.invariant import (PhysicalSet, affine_gains,
                                             curvature_disturbance_set, physical_pairs)

    d = ctx.data
    try:
        pset = PhysicalSet.from_dict(inv["parameter_set"])
        if [float(v) for v in pset.speed_range_mps] != [float(v) for v in vr]:
            return ["invariant.parameter_set speed range differs from invariant.speed_range_mps"]
        wit = pset.witnesses
        if wit is None or wit.shape[1] != 5 or not np.all(pset.contains(wit)):
            return ["invariant.parameter_set.witnesses (the data rows at the extremes of V, "
                    "2Cf + 2Cr, 2Cf - 2Cr) missing or outside the stated set"]
        norm = d.get("normalization") or {}
        k = np.asarray(d["gains"], float)
        sched = ((None, None, None, None) if np.all(k == k[:1]) else
                 (norm.get("offset"), norm.get("scale"), d.get("U_s"),
                  d["polytope"]["vertices_eta"]))
        entries = [("invariant", inv, pset, pz, lam)]
        for i, cap in enumerate(inv.get("by_speed_cap") or []):
            sub = PhysicalSet((pset.speed_range_mps[0], float(cap["speed_max_mps"])),
                              pset.stiffness_vertices_nprad, pset.n_tangents)
            entries.append((f"invariant.by_speed_cap[{i}]", cap, sub,
                            np.asarray(cap["Pz"], float).reshape(4, 4), float(cap["lambda"])))
    except Exception as exc:  # noqa: BLE001 - malformed entry fails the check
        return [f"invariant.parameter_set: {exc}"]
    out = []
    for name, entry, ps, p, lm in entries:
        vt = ps.vertices_theta
        a, b, _ = ctx.models(vt)
        try:
            k = affine_gains(ctx.gains, vt, *sched)
        except Exception as exc:  # noqa: BLE001
            return out + [f"{name}: gains not affine in theta ({exc})"]
        dist = curvature_disturbance_set(
            lambda v: model_from_numbers(ctx.vehicle, [v, 1.0, 1.0, 1.0, 1.0])[2],
            ps.speed_range_mps, km, lk, ay)
        # pairs from the rebuilt models' structure (B of the stiffness vertex only)
        pairs = physical_pairs(ps, b, sched[3] is None)
        out += _invariant_reasons(name, entry, a, b, k, p, lm, dist, lk, ctx.state_scale,
                                  None, pairs)
    return out


for _name, _key, _fn in (("vehicle", None, _check_vehicle), ("scalars", None, _check_scalars),
                         ("vertex set", None, _check_vertex_set), ("models", None, _check_models),
                         ("lmis", None, _check_lmis), ("constraints", None, _check_constraints),
                         ("residual", "residual", _check_residual),
                         ("invariant", "invariant", _check_invariant)):
    register_recheck(_name, _key, _fn)
# issue #10: the delay-margin certificate (numpy re-check in synthesis.delay)
register_recheck("delay margin", "delay_margin", _delay_check)
register_recheck("l2 gain", "l2_gain", _l2_check)


def _feedforward_check(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """The design's feed-forward entry: known mode, lead and own preview in range
    (:func:`lpvlane.synthesis.ffloop.design_preview`)."""
    from lpvlane.synthesis.ffloop import design_preview

    try:
        design_preview(ctx.data["feedforward"], "controller.json")
    except LpvlaneError as exc:
        return [str(exc)]
    return []


register_recheck("feedforward", "feedforward", _feedforward_check)


def _stiffness_check(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """The stiffness-uncertainty product set: the Phi conditions at every polytope vertex
    with the axle stiffnesses scaled by each stored scale (models rebuilt from the vehicle
    numbers), the file's gains tied to their scheduled vertex, P, tau, alpha, gamma."""
    from lpvlane.synthesis.residual import certify_product
    from lpvlane.synthesis.stiffness_set import StiffnessProductSet

    d = ctx.data
    try:
        sps = StiffnessProductSet.from_controller(d)
    except (LpvlaneError, KeyError, TypeError, ValueError) as exc:
        return [f"stiffness_uncertainty: {exc}"]
    if sps is None:
        return ["stiffness_uncertainty: empty entry"]
    a, b, _ = ctx.models(sps.vertices_theta)
    r = certify_product(sps, a, b, ctx.gains, ctx.P, float(d["tau"]), float(d["alpha"]),
                        float(d["gamma"]), state_scale=ctx.state_scale, margin=VERIFY_MARGIN,
                        min_eig_p=VERIFY_MIN_EIG_P)
    return [f"stiffness product set: {x}" for x in r.reasons]


register_recheck("stiffness uncertainty", "stiffness_uncertainty", _stiffness_check)


def _gain_blend_check(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """The second (gentle-road) gain set of a blended design: shape and band, then the same
    Phi conditions (every vertex, and every stiffness-set vertex when the file has one), gain
    bound and initial set with the file's P, tau, alpha, gamma: both gain sets share P, so
    every blend of them is certified for any time variation of the blend weight."""
    from lpvlane.synthesis.certificate import check_constraints
    from lpvlane.synthesis.residual import certify_product
    from lpvlane.synthesis.stiffness_set import StiffnessProductSet

    d = ctx.data
    gb = d["gain_blend"]
    if not isinstance(gb, dict) or "gains_gentle" not in gb or "ay_mps2" not in gb:
        return ["gain_blend: allowed a table with gains_gentle (P x 1 x 4) and ay_mps2 [lo, hi]"]
    try:
        gg = np.array(gb["gains_gentle"], float).reshape(ctx.gains.shape)
        lo, hi = (float(v) for v in gb["ay_mps2"])
    except (TypeError, ValueError) as exc:
        return [f"gain_blend: {exc}; allowed: gains_gentle of shape {ctx.gains.shape}, "
                "ay_mps2 = [lo, hi]"]
    out = []
    if not np.all(np.isfinite(gg)):
        out.append("gain_blend.gains_gentle has non-finite entries")
    if not (0.0 <= lo < hi <= 100.0):
        out.append(f"gain_blend.ay_mps2 = [{lo:g}, {hi:g}]; allowed: 0 <= lo < hi <= 100 m/s^2")
    if out:
        return out
    r = certify(ctx.A, ctx.B, gg, ctx.P, float(d["tau"]), float(d["alpha"]), float(d["gamma"]),
                state_scale=ctx.state_scale, margin=VERIFY_MARGIN, min_eig_p=VERIFY_MIN_EIG_P)
    out += [f"gain_blend (gentle gains): {x}" for x in r.reasons]
    if d.get("stiffness_uncertainty") is not None:
        try:
            sps = StiffnessProductSet.from_controller(d)
        except (LpvlaneError, KeyError, TypeError, ValueError) as exc:
            return out + [f"gain_blend: stiffness_uncertainty: {exc}"]
        if sps is not None:
            a, b, _ = ctx.models(sps.vertices_theta)
            r2 = certify_product(sps, a, b, gg, ctx.P, float(d["tau"]), float(d["alpha"]),
                                 float(d["gamma"]), state_scale=ctx.state_scale,
                                 margin=VERIFY_MARGIN, min_eig_p=VERIFY_MIN_EIG_P)
            out += [f"gain_blend (gentle gains), stiffness product set: {x}" for x in r2.reasons]
    bound = (d.get("settings") or {}).get("gain_bound_rad")
    if isinstance(bound, (int, float)) and 0 < float(bound) <= 1.5:
        _, reasons = check_constraints(ctx.P, gg, ctx.state_scale, float(bound))
        out += [f"gain_blend (gentle gains): {x}" for x in reasons]
    return out


register_recheck("gain blend", "gain_blend", _gain_blend_check)


def _yaw_observer_check(ctx: VerifyContext, rep: CertificateReport) -> list[str]:
    """The design's yaw-rate observer entry: known keys, values in range."""
    from lpvlane.synthesis.ffloop import check_yaw_observer_entry

    try:
        check_yaw_observer_entry(ctx.data["yaw_observer"])
    except LpvlaneError as exc:
        return [str(exc)]
    return []


register_recheck("yaw observer", "yaw_observer", _yaw_observer_check)


def verify_controller_json(path_or_dict: str | Path | dict, margin: float | None = None,
                           model_rtol: float | None = None) -> CertificateReport:
    """Re-verify a controller from the file alone (numpy only, physics and library tolerances).

    Checks, in order (:data:`RECHECKS`): the vehicle numbers are physical; ``alpha > 0``,
    ``tau > 0``; a non-empty vertex set consistent with ``vertices_eta``, ``normalization`` and
    ``U_s``; the vertex models rebuilt from the vehicle numbers (the stored ones must match and
    are never used); ``Phi_pp < 0``, ``Phi_pq + Phi_qp < 0`` and ``P > 0`` with the library's
    margin (the file's ``certificate.margin`` is ignored); the gain bound and the initial set;
    the residual product set (when present: its box against the data range and margin, the
    witness samples inside, the Phi conditions at every product vertex); the bounded invariant
    ellipsoid (when present). ``certified`` is False with ``reasons`` on any failure; a file
    that is structurally malformed raises ConfigError (one line naming the key).

    ``margin`` may only make the LMI check stricter than the library's; ``model_rtol`` is
    accepted for compatibility and ignored.
    """
    from lpvlane.synthesis.threads import single_blas_thread

    data = read_controller_json(path_or_dict)
    with single_blas_thread():
        return _verify(data, margin)


def _verify(data: dict, margin: float | None) -> CertificateReport:
    """The re-checks of :func:`verify_controller_json` on a structurally checked mapping."""
    ctx = VerifyContext(data)
    rep = CertificateReport(np.inf, (0, 0), -np.inf, [], float(data["gamma"]),
                            float(data["alpha"]), float(data["tau"]), False)
    reasons: list[str] = []
    for name, key, fn in RECHECKS:
        if key is not None and key not in data:
            continue
        if name in ("lmis", "residual", "invariant") and ctx.A is None:
            break  # no physics models: nothing further can be checked
        try:
            reasons += fn(ctx, rep)
        except (ValueError, np.linalg.LinAlgError, TypeError, KeyError, IndexError) as exc:
            reasons.append(f"{name}: {type(exc).__name__}: {exc}")
        if name == "vertex set" and reasons:
            break  # an inconsistent vertex set makes every later number meaningless
    if margin is not None and rep.max_eig_phi > -max(margin, VERIFY_MARGIN):
        reasons.append(f"max eig Phi = {rep.max_eig_phi:.3e} > -{margin:g}")
    rep.reasons = reasons
    rep.certified = not reasons
    rep.gamma_required = data["certificate"].get("gamma_required")
    rep.gamma_holds = data["certificate"].get("gamma_holds")
    rep.coverage_collected = (data["certificate"].get("coverage_collected")  # type: ignore
                              if "residual" in data else None)
    return rep


class OnlineController:
    """The gain-scheduled controller of a controller.json: ``delta = K(theta) x``.

    ``xi(theta)`` maps theta -> normalised -> ``eta = U_s' theta_n`` -> convex coordinates in
    the stored polytope (:class:`lpvlane.lpv.membership.Membership`); a theta whose eta lies
    outside is projected onto the polytope and counted in ``outside_count``.
    """

    def __init__(self, data: dict) -> None:
        self.data = data
        self.design = data["design"]
        self.gains = np.array(data["gains"], float).reshape(len(data["gains"]), 1, -1)
        norm = data.get("normalization")
        if self.design == "lti" or norm is None or data.get("U_s") is None:
            self._offset = self._scale = self._us = None
            self._coords = None
        else:
            self._offset = np.asarray(norm["offset"], float)
            self._scale = np.asarray(norm["scale"], float)
            self._us = np.asarray(data["U_s"], float)
            self._coords = Membership(
                polytope_from_vertices(np.asarray(data["polytope"]["vertices_eta"])))
        self.outside_count = 0
        self.calls = 0

    def eta(self, theta: np.ndarray) -> np.ndarray | None:
        """Reduced scheduling variable (None for the lti design)."""
        if self._us is None:
            return None
        return ((np.asarray(theta, float) - self._offset) / self._scale) @ self._us

    def xi(self, theta: np.ndarray) -> np.ndarray:
        """Convex coordinates (N_v,) of theta (l,) or (N, N_v) for a batch (N, l)."""
        th = np.asarray(theta, float)
        batch = th.ndim == 2
        n = th.shape[0] if batch else 1
        self.calls += n
        if self._coords is None:
            return np.ones((n, 1)) if batch else np.ones(1)
        eta = self.eta(th)
        xi = self._coords.coords_batch(eta) if batch else self._coords.coords(eta)
        self.outside_count = self._coords.outside_count
        return xi

    def gain(self, theta: np.ndarray) -> np.ndarray:
        """K(theta) (1, 4) for one theta, (N, 1, 4) for a batch."""
        xi = self.xi(theta)
        if xi.ndim == 2:
            return np.einsum("np,pij->nij", xi, self.gains)
        return np.tensordot(xi, self.gains, axes=1)

    def steer(self, theta: np.ndarray, x: np.ndarray) -> float:
        """delta = K(theta) x [rad] for one state x (4,)."""
        return float((self.gain(theta) @ np.asarray(x, float).reshape(-1, 1))[0, 0])


#: SHA-256 (:func:`lpvlane.atomic.sha256_obj`) of the controller contents this process has
#: re-verified successfully in :func:`load_controller` (at most :data:`_VERIFIED_MAX`).
_VERIFIED: dict[str, bool] = {}
_VERIFIED_MAX = 256


def load_controller(path_or_dict: str | Path | dict, verify: bool = True) -> OnlineController:
    """Rebuild the online controller; with ``verify`` a failed re-verification raises
    :class:`~lpvlane.errors.CertificateError`.

    A content that re-verified once is not re-verified again in the same process: the
    verdict is memoised by the SHA-256 of the parsed content (the very mapping the controller
    is built from), so a file changed in any number after its first load is verified anew.
    Failures are never memoised.
    """
    from lpvlane.atomic import sha256_obj

    data = read_controller_json(path_or_dict)
    if verify:
        key = sha256_obj(data)
        if key not in _VERIFIED:
            rep = verify_controller_json(data)
            if not rep.certified:
                raise CertificateError(f"controller fails re-verification: {rep.reasons}")
            if len(_VERIFIED) >= _VERIFIED_MAX:
                _VERIFIED.clear()
            _VERIFIED[key] = True
    return OnlineController(data)


def cli_verify(args: Any) -> int:
    """Handler of ``lpvlane verify``: 0 if the file re-verifies, 1 with the reasons if not."""
    rep = verify_controller_json(args.controller)
    cov = getattr(rep, "coverage_collected", None)
    print(f"{args.controller}: max eig Phi {rep.max_eig_phi:.4g}"
          + (f", product set {rep.residual_max_eig_phi:.4g}"  # type: ignore[attr-defined]
             if hasattr(rep, "residual_max_eig_phi") else "")
          + (f", certified coverage of the collected data {100 * cov:.1f} %"
             if cov is not None else "")
          + f": certified = {rep.certified}")
    inv = read_controller_json(args.controller).get("invariant") or {}
    if "lambda" in inv:  # the bounded-disturbance lane bound (re-checked above)
        vr = inv["speed_range_mps"]
        caps = "".join(f", <= {c['e_y_max_m']:.3f} m up to {c['speed_max_mps'] * 3.6:.1f} km/h"
                       for c in inv.get("by_speed_cap") or [])
        print(f"  lane bound |e_y| <= {inv['e_y_max_m']:.3f} m for V {vr[0]:.1f}-{vr[1]:.1f} m/s"
              f"{caps} ({inv.get('vertex_set')}; |kappa| <= {inv['kappa_max_1pm']:.4g} 1/m"
              + (f", V^2 |kappa| <= {inv['ay_max_mps2']:.3g} m/s^2" if inv.get("ay_max_mps2")
                 else "") + ")")
    for r in rep.reasons:
        print(f"  fails: {r}")
    return 0 if rep.certified else 1
