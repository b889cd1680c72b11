"""controller.json: writer (atomic), loader (online controller) and numpy-only re-verification.

The schema ``lpvlane.controller/1`` is documented in ``docs/synthesis.md``. The file holds
everything needed to run and to re-verify the controller without lpvlane's internals: the
vehicle numbers, conventions, theta normalisation, U_s, the polytope (in eta and theta), the
vertex models, the gains, P, tau, alpha, gamma, the state scaling D of the perturbation norm and
the certificate numbers. :func:`verify_controller_json` rebuilds the vertex models from the
vehicle numbers (formulas below), compares them with the stored ones and re-checks the LMIs.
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
from lpvlane.errors import CertificateError, ConfigError
from lpvlane.synthesis.certificate import CertificateReport, certify
from lpvlane.lpv.membership import Membership
from lpvlane.lpv.polytope import polytope_from_vertices

SCHEMA = "lpvlane.controller/1"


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


def controller_dict(design: "Design", vehicle: "VehicleParams", reduction: dict | None = None) -> dict:
    """The controller.json content of a :class:`~lpvlane.synthesis.design.Design`."""
    s = design.settings
    a, b, e = [], [], []
    veh = {"name": getattr(vehicle, "name", ""), "mass_kg": vehicle.mass_kg,
           "yaw_inertia_kgm2": vehicle.yaw_inertia_kgm2, "lf_m": vehicle.lf_m,
           "lr_m": vehicle.lr_m, "lookahead_m": vehicle.lookahead_m}
    for vt in design.vertices_theta:
        ai, bi, ei = model_from_numbers(veh, vt)
        a.append(ai.tolist())
        b.append(bi.tolist())
        e.append(ei.tolist())
    lti = design.kind == "lti"
    norm = (reduction or {}).get("normalization") or {}
    if design.kind == "lpv-full":
        us = np.eye(len(THETA_NAMES)).tolist()
    elif design.kind == "lpv-reduced":
        us = (reduction or {}).get("U_s")
    else:
        us = None
    rep: CertificateReport = design.certificate
    return {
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
        "certificate": {"max_eig_phi": rep.max_eig_phi, "min_eig_P": rep.min_eig_P,
                        "gamma_required": design.gamma_required,
                        "gamma_holds": design.gamma_holds, "certified": rep.certified,
                        "margin": s.certificate_margin,
                        "closed_loop_max_real": rep.closed_loop_max_real},
        "invariant": None if design.invariant is None else design.invariant.as_dict(),
        "data": {"n_samples": design.n_samples, "outside_count": design.outside_count},
        "timings": {"compile_s": design.compile_s, "solve_s": design.solve_s,
                    "lmi_count": design.lmi_count, "n_vertices": design.n_vertices,
                    "solver": design.solver, "status": design.status},
        "settings": s.to_dict(),
    }


def write_controller_json(data: dict, path: str | Path) -> Path:
    """Write atomically (lpvlane.atomic: temporary file in the same folder, then rename)."""
    return atomic_write_text(path, json.dumps(data, indent=1, allow_nan=True))


def read_controller_json(path_or_dict: str | Path | dict) -> dict:
    """Read and check the schema tag and the required keys."""
    from lpvlane.synthesis.controller_schema import check_controller_dict
    from lpvlane.validation import read_json

    if isinstance(path_or_dict, dict):
        data, ctx = path_or_dict, "controller"
    else:
        data, ctx = read_json(path_or_dict, "controller", allow_nan=True), str(path_or_dict)
    if data.get("schema") != SCHEMA:
        raise ConfigError(f"{ctx}: schema = {data.get('schema')!r:.60}; allowed: {SCHEMA!r} "
                          "(a file written by `lpvlane design`)")
    # keys, types, shapes, finite numbers (one line naming the key)
    return check_controller_dict(data, ctx)


def verify_controller_json(path_or_dict: str | Path | dict, margin: float | None = None,
                           model_rtol: float = 1e-9) -> CertificateReport:
    """Re-verify a controller from the file alone (numpy only).

    Checks: the stored vertex models equal the model rebuilt from the vehicle numbers and
    ``vertices_theta``; ``Phi_pp < 0``, ``Phi_pq + Phi_qp < 0`` with the stored P, K, tau,
    alpha, gamma; ``P > 0``. The returned report has ``certified`` False (and ``reasons``) on
    any failure; it never raises for a failed check.
    """
    data = read_controller_json(path_or_dict)
    a = np.array([vm["A"] for vm in data["vertex_models"]], float)
    b = np.array([vm["B"] for vm in data["vertex_models"]], float)
    k = np.array(data["gains"], float).reshape(a.shape[0], 1, a.shape[1])
    p = np.array(data["P"], float)
    mrg = data["certificate"].get("margin", 1e-9) if margin is None else margin
    rep = certify(a, b, k, p, float(data["tau"]), float(data["alpha"]), float(data["gamma"]),
                  state_scale=data.get("state_scale"), margin=mrg)
    vt = data["polytope"]["vertices_theta"]
    for i, th in enumerate(vt):
        ai, bi, _ = model_from_numbers(data["vehicle"], th)
        if not (np.allclose(ai, a[i], rtol=model_rtol, atol=1e-12)
                and np.allclose(bi, b[i], rtol=model_rtol, atol=1e-12)):
            rep.certified = False
            rep.reasons.append(f"vertex model {i} differs from the vehicle numbers")
    rep.gamma_required = data["certificate"].get("gamma_required")
    rep.gamma_holds = data["certificate"].get("gamma_holds")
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


def load_controller(path_or_dict: str | Path | dict, verify: bool = True) -> OnlineController:
    """Rebuild the online controller; with ``verify`` a failed re-verification raises
    :class:`~lpvlane.errors.CertificateError`."""
    data = read_controller_json(path_or_dict)
    if verify:
        rep = verify_controller_json(data)
        if not rep.certified:
            raise CertificateError(f"controller fails re-verification: {rep.reasons}")
    return OnlineController(data)
