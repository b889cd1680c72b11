"""LMI synthesis of the robust polytopic LPV lane-keeping controller (paper's theorem, convex form).

Public API
----------
SynthesisSettings            frozen, validated settings shared by every design
design(kind, reduction, lpv, settings, theta_data)   lti | lpv-full | lpv-reduced -> Design
design_lti, design_polytopic lower-level designs
alpha_max, gamma_max         bisections (compile once, cp.Parameter)
certify                      numpy re-check of Phi_pq in the paper's P form
invariant_ellipsoid          invariant set under bounded curvature
controller_dict, write_controller_json, read_controller_json, verify_controller_json,
load_controller              controller.json (schema lpvlane.controller/1)
"""

from lpvlane.synthesis.certificate import CertificateReport, certify, gamma_required, phi_matrix
from lpvlane.synthesis.design import (DESIGN_KINDS, NOISE_AWARE_KINDS, Design, alpha_max,
                                      design, design_lti, design_polytopic, diagnose, gamma_max,
                                      lti_point, scale_models, vertex_models)
from lpvlane.synthesis.export import (SCHEMA, OnlineController, controller_dict, load_controller,
                                      model_from_numbers, read_controller_json,
                                      verify_controller_json, write_controller_json)
from lpvlane.synthesis.invariant import InvariantEllipsoid, invariant_ellipsoid
from lpvlane.synthesis.lmi import LmiProblem, build_problem
from lpvlane.synthesis.settings import OBJECTIVES, SynthesisSettings

__all__ = [
    "CertificateReport", "certify", "gamma_required", "phi_matrix",
    "DESIGN_KINDS", "NOISE_AWARE_KINDS", "Design", "alpha_max", "design", "design_lti",
    "design_polytopic", "diagnose", "gamma_max", "lti_point", "scale_models", "vertex_models",
    "SCHEMA", "OnlineController", "controller_dict", "load_controller", "model_from_numbers",
    "read_controller_json", "verify_controller_json", "write_controller_json",
    "InvariantEllipsoid", "invariant_ellipsoid", "LmiProblem", "build_problem", "OBJECTIVES",
    "SynthesisSettings",
]
