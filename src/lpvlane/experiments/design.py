"""``lpvlane design``: LMI synthesis from reduction.json (+ theta.npz) to controller.json.

The library entry point :func:`run_design` is what ``reproduce`` calls; :func:`cli_design` is the
command-line handler (parser in :mod:`lpvlane.cli`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from lpvlane.errors import ConfigError, InfeasibleError
from lpvlane.experiments.common import plant_differences, plant_record
from lpvlane.lpv.io import (DESIGN_REQUIRED, read_reduction_dict, read_theta_npz,
                            resolve_data_file)
from lpvlane.outdir import check_output_file
from lpvlane.synthesis import Design, SynthesisSettings, controller_dict, write_controller_json
from lpvlane.synthesis.design import DEFAULT_KAPPA_MAX
from lpvlane.validation import from_mapping, read_toml
from lpvlane.vehicle import VehicleParams, lane_keeping_lpv, load_vehicle
from lpvlane.vehicle.tyre import load_tyre

#: Keys of the ``[design]`` table of a design configuration.
DESIGN_KEYS = ("vehicle", "kappa_max_1pm")


def settings_from_toml(path: str | Path | None) -> tuple[SynthesisSettings, dict[str, Any]]:
    """The design's part of the one config schema (:func:`lpvlane.experiments.config.load_settings`).

    Returns the ``[synthesis]`` settings and ``{"kappa_max_1pm": ...}`` from ``[design]``, plus
    ``"vehicle"`` only when the file sets the top-level ``vehicle =`` (otherwise the design uses
    the data's own vehicle). Unknown keys and wrong types anywhere in the file are rejected.
    """
    from lpvlane.experiments.config import load_settings

    if path is None:
        return SynthesisSettings(), {}
    st = load_settings(path)
    extra: dict[str, Any] = {"kappa_max_1pm": st.design.kappa_max_1pm}
    if "vehicle" in read_toml(path):
        extra["vehicle"] = st.vehicle
    return st.synthesis, extra


def design_vehicle(red: dict, vehicle: str | None = None, context: str = "reduction"
                   ) -> tuple[VehicleParams, dict]:
    """The vehicle to design for, and its :func:`plant_record`, from the reduction's data.

    Without ``vehicle`` the data's own vehicle is used (``data_meta.plant``, all parameters as
    collected). With ``vehicle`` (a preset name or TOML path) it must be the plant the data
    were collected with (same parameter hash), otherwise ConfigError names the differences.
    """
    meta = red.get("data_meta") if isinstance(red.get("data_meta"), dict) else {}
    plant = meta.get("plant") if isinstance(meta.get("plant"), dict) else None
    if vehicle is None and plant is None and isinstance(meta.get("vehicle"), str):
        vehicle = meta["vehicle"]  # data written before parameter hashes were recorded
    if vehicle is None and plant is not None:
        try:
            veh = from_mapping(VehicleParams, {**plant["params"]["vehicle"],
                                               "name": plant.get("vehicle_name", "data"),
                                               "tyre": plant.get("tyre_name", "")},
                               context=f"{context}: data_meta.plant.params.vehicle")
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"{context}: data_meta.plant is incomplete ({exc}); allowed: the "
                              "record written by `lpvlane collect`") from None
        return veh, plant
    veh = load_vehicle(vehicle if vehicle is not None else "bmw_320i")
    rec = plant_record(veh, load_tyre(veh.tyre))
    if plant is not None and plant.get("sha256") != rec["sha256"]:
        raise ConfigError(
            f"{context}: the data were collected with vehicle {plant.get('vehicle_name')!r} / "
            f"tyre {plant.get('tyre_name')!r}, the design asks for {vehicle!r}, which differs "
            f"({plant_differences(plant.get('params', {}), rec['params'])}); leave the vehicle "
            "unset to design for the data's vehicle, or collect data with this one")
    if plant is None and isinstance(meta.get("vehicle"), str) and meta["vehicle"] != veh.name:
        raise ConfigError(f"{context}: the data were collected with vehicle "
                          f"{meta['vehicle']!r}, the design asks for {veh.name!r}")
    return veh, rec


def run_design(reduction_json: str | Path | dict, design: str = "lpv-reduced",
               theta_npz: str | Path | None = None, settings: SynthesisSettings | None = None,
               out: str | Path | None = None, vehicle: str | None = None,
               kappa_max: float | None = DEFAULT_KAPPA_MAX) -> Design:
    """Design one controller and (optionally) write controller.json.

    Parameters
    ----------
    reduction_json : path or dict
        reduction.json (schema lpvlane.reduction/1).
    design : str
        ``"lti"``, ``"lpv-full"`` or ``"lpv-reduced"``.
    theta_npz : path, optional
        Data for the gamma check; default the ``data_file`` named in reduction.json, taken
        relative to the reduction file's folder and checked against its ``data_sha256``.
        Without data, gamma_required is not computed.
    settings : SynthesisSettings, optional
        Identical for every design kind (default settings if None).
    out : path, optional
        Where to write controller.json (checked for writability before the synthesis).
    vehicle : str, optional
        Preset name or TOML path; default the vehicle the data were collected with. A vehicle
        that differs from the data's is an error (:func:`design_vehicle`).
    kappa_max : float, optional
        Curvature bound of the invariant set [1/m].

    Raises
    ------
    InfeasibleError
        With ``diagnosis`` (vertices failing alone, alpha_max, suggestions).
    ConfigError
        Unreadable inputs, a data file that changed, a vehicle mismatch.
    """
    if out is not None:
        check_output_file(out, (".json",))
    if isinstance(reduction_json, dict):
        red, ctx = reduction_json, "reduction"
        src = red.get("data_file")
        data_path = Path(src) if src and Path(src).is_absolute() else None
    else:
        red, ctx = read_reduction_dict(reduction_json, DESIGN_REQUIRED), str(reduction_json)
        data_path = None if theta_npz is not None else resolve_data_file(reduction_json, red)
    if theta_npz is not None:
        data_path = Path(theta_npz)
    theta = None
    if data_path is not None:
        theta = read_theta_npz(data_path, n_theta=int(red["l"]))[0]
    veh, plant = design_vehicle(red, vehicle, ctx)
    lpv = lane_keeping_lpv(veh)
    # Residual-aware certificate, certified coverage and the bounded invariant set (#11);
    # the disturbance set uses the roll-limited a_y of the default speed control.
    from lpvlane.control.speed import SpeedPlanSettings
    from lpvlane.synthesis.certified import design_certified, roll_limited_ay

    st = settings or SynthesisSettings()
    ay_max = roll_limited_ay(veh, SpeedPlanSettings().roll_max_rad)
    tried: list[tuple[float, float | None, Design, dict]] = []
    for floor in yaw_floor_candidates(design, st):
        s_f = st if floor is None else st.replace(robust_yaw_gain_scale_min=floor)
        d = design_certified(design, red, lpv, s_f, theta, kappa_max, ay_max)
        if any(np.array_equal(t[2].gains, d.gains) for t in tried):
            continue  # the floor changed nothing (no vertex reaches it): same design, same drive
        record = verified_record(d, lambda d=d: design_record(d, veh, red, plant, theta),
                                 design)
        if st.design_preview:
            # The design's own curvature preview, driven on its design vehicle
            # (experiments.preview)
            from lpvlane.experiments.preview import with_design_preview

            d.extra["feedforward"] = with_design_preview(
                record, st.design_preview_candidates_s, st.compensated_latency_s,
                st.camera_noise_m)
            record = design_record(d, veh, red, plant, theta)
        tried.append((_manoeuvre_score(d), floor, d, record))
    _, floor, d, record = min(tried, key=lambda t: t[0])
    if floor is not None:
        # which floor the design manoeuvres chose (synthesis.yaw_shaping, docs section 21)
        d.extra["yaw_gain_shaping"] = dict(d.extra.get("yaw_gain_shaping") or {}, floor_choice={
            "candidates": [t[1] for t in tried], "chosen": floor,
            "geo_mean_rms_m": [None if not math.isfinite(t[0]) else t[0] for t in tried],
            "basis": "smallest geometric-mean RMS e_y of the design manoeuvres "
                     "(lpvlane.experiments.preview), each design at its own preview; floors "
                     "that give the same gains as an earlier one are not driven again"})
        record = design_record(d, veh, red, plant, theta)
    if out is not None:
        write_controller_json(record, out)
    return d


def yaw_floor_candidates(design: str, st: SynthesisSettings) -> list[float | None]:
    """Floors of the yaw-rate gain shaping to design with (``[None]``: the settings' own).

    ``lpv-reduced-robust`` with the design preview on tries every
    ``st.design_yaw_floor_candidates`` and keeps the one its design manoeuvres drive best; every
    other kind, or without the preview (``lpvlane reproduce``), has one design."""
    if design != "lpv-reduced-robust" or not st.design_preview \
            or not st.design_yaw_floor_candidates or st.robust_vertex_set != "reduced" \
            or st.robust_yaw_gain_scale_min >= 1.0:  # 1 = shaping off, whatever the candidates
        return [None]
    return [float(f) for f in st.design_yaw_floor_candidates]


def _manoeuvre_score(d: Design) -> float:
    """Smallest geometric-mean RMS e_y [m] of the design's own preview run (inf: none)."""
    rec = (d.extra.get("feedforward") or {}).get("preview") or {}
    vals = [v for v in rec.get("geo_mean_rms_m") or [] if v is not None]
    return float(min(vals)) if vals else math.inf


def verified_record(d: Design, make_record: Any, design: str) -> dict:
    """controller.json content of ``d`` that passes ``lpvlane verify`` (every registered numpy
    re-check, from the file alone): a design is never written that its own verification
    refuses. If only the optional gentle-road gains (``gain_blend``) fail, the design is kept
    without them (RuntimeWarning; the curve gains carry the certificate alone, as when the
    shaping is off); any other failure is a :class:`CertificateError` with the reasons.

    Found in session 16: with ``robust_cost_state_weights = [0.025, 0.001, 0.25, 0.25]`` the
    Ford's lpv-reduced-robust design wrote gentle gains whose Phi condition fails with the
    stored P (max eig 8e-3 at pair (0, 0)): the residual certificate had replaced P by an
    analysis of the curve gains alone (fixed since, :mod:`lpvlane.synthesis.residual`); this
    check keeps any such inconsistency out of the files (docs/synthesis.md section 19).
    """
    import warnings

    from lpvlane.errors import CertificateError
    from lpvlane.synthesis.export import verify_controller_json

    record = make_record()
    rep = verify_controller_json(record)
    # every reason of the gain-blend re-check starts with "gain_blend" (export._gain_blend_check)
    if not rep.certified and d.extra.get("gain_blend") is not None \
            and all(str(r).startswith("gain_blend") for r in rep.reasons):
        warnings.warn(f"{design}: the gentle-road gains fail re-verification "
                      f"({rep.reasons[0]}); the design is stored without them", RuntimeWarning,
                      stacklevel=2)
        d.extra["gain_blend"] = None
        record = make_record()
        rep = verify_controller_json(record)
    if not rep.certified:
        raise CertificateError(f"{design}: the controller would fail re-verification: "
                               f"{'; '.join(map(str, rep.reasons))}")
    return record


def design_record(d: Design, veh: VehicleParams, red: dict, plant: dict,
                  theta: Any = None) -> dict:
    """controller.json content: :func:`controller_dict` plus the plant parameter record."""
    data = controller_dict(d, veh, red, theta_data=theta)
    data["plant"] = plant
    return data


def format_table(d: Design) -> str:
    """The certificate table printed by ``lpvlane design``."""
    def f(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    rows = [("design", d.kind), ("vertices", d.n_vertices), ("LMIs", d.lmi_count),
            ("objective", d.objective), ("solver / status", f"{d.solver} / {d.status}"),
            ("alpha [1/s]", d.alpha), ("alpha_max [1/s]", d.alpha_max), ("gamma [1/s]", d.gamma),
            ("gamma_required (data)", d.gamma_required), ("gamma holds", d.gamma_holds),
            ("max eig Phi (P norm 1)", d.max_eig_phi), ("min eig P / max eig P", d.min_eig_P),
            ("max Re eig(A_p + B_p K_p) [1/s]", max(d.certificate.closed_loop_max_real)),
            ("certified", d.certified), ("compile / solve [s]", f"{d.compile_s:.3f} / "
                                                                f"{d.solve_s:.3f}"),
            ("samples outside polytope", f"{d.outside_count} of {d.n_samples}")]
    # The invariant controller.json stores as "invariant": the bounded one (#11, the curvature
    # and residual disturbance set) when it was found, else the decay-rate one.
    binv = d.extra.get("bounded_invariant")
    inv = binv if binv is not None else d.invariant
    if inv is not None:
        rows += [("invariant set", binv.set_name if binv is not None else "decay rate"),
                 ("invariant |e_yL| <= [m]", inv.e_yL_max_m),
                 ("invariant |e_y| <= [m]", inv.e_y_max_m),
                 ("invariant |delta| <= [deg]", math.degrees(inv.steer_max_rad))]
    pv = (d.extra.get("feedforward") or {}).get("preview")
    if pv is not None:  # the design's own curvature preview (experiments.preview)
        rows.append(("own preview [s] (design vehicle)",
                     pv.get("preview_s") if pv.get("preview_s") is not None
                     else pv.get("status", "-")))
    gb, gbs = d.extra.get("gain_blend"), d.extra.get("gain_blend_status")
    if gb is not None:  # gentle-road gains (synthesis.share_floor), blended by previewed a_y
        lo, hi = gb["ay_mps2"]
        rows.append(("gentle-road gains", f"used below a_y {lo:g}-{hi:g} m/s^2"))
    elif isinstance(gbs, dict) and gbs.get("status") and not gbs.get("applied"):
        rows.append(("gentle-road gains", f"not used: {gbs['status']}"))
    ys = d.extra.get("yaw_gain_shaping")
    if isinstance(ys, dict):  # synthesis.yaw_shaping: yaw-rate gains under the latency target
        rows.append(("yaw-rate gain scales (vertices)",
                     " ".join(f"{c:.2f}" for c in ys["vertex_scales"]) if ys.get("applied")
                     else f"none: {ys.get('status', '-')}"))
        fc = ys.get("floor_choice")
        if isinstance(fc, dict):  # chosen per design on the design manoeuvres
            rows.append(("yaw-rate floor (design manoeuvres)",
                         f"{fc['chosen']:g} of " + " / ".join(f"{c:g}" for c in fc["candidates"])))
    width = max(len(r[0]) for r in rows)
    lines = [f"{k:<{width}}  {f(v)}" for k, v in rows]
    lines.append("gains K_p (delta [rad] = K x, x = [e_yL m, de_y m/s, e_psi rad, r rad/s]):")
    lines += [f"  {p:2d}: " + " ".join(f"{x:+.4f}" for x in k.ravel())
              for p, k in enumerate(d.gains)]
    return "\n".join(lines)


def cli_design(args: Any) -> int:
    """Handler of ``lpvlane design``; returns 0 on success, 3 if the LMIs are infeasible."""
    check_output_file(args.out, (".json",))
    settings, extra = settings_from_toml(getattr(args, "config", None))
    try:
        d = run_design(args.reduction, args.design, getattr(args, "theta", None), settings,
                       args.out, vehicle=extra.get("vehicle"),
                       kappa_max=extra.get("kappa_max_1pm", DEFAULT_KAPPA_MAX))
    except InfeasibleError as exc:
        print(f"lpvlane design: infeasible: {exc}")
        for k, v in exc.diagnosis.items():
            print(f"  {k}: {v}")
        return 3
    print(format_table(d))
    print(f"wrote {args.out}")
    return 0
