"""Settings of the LMI synthesis: one frozen, validated dataclass shared by all three designs.

Every design (``lti``, ``lpv-full``, ``lpv-reduced``) is solved with the *same*
:class:`SynthesisSettings` object so that comparisons are fair; the object is stored in the
:class:`~lpvlane.synthesis.design.Design` result and in ``controller.json``.

Units: rates in 1/s, angles in rad, lengths in m; the state is
``x = [e_yL, de_y, e_psi, r]`` (see :mod:`lpvlane.conventions`).
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from typing import Any

from lpvlane.errors import ParameterError
from lpvlane.synthesis.ffloop import YAW_OBSERVER_AUTHORITY_DEFAULT
from lpvlane.validation import check_choice, check_int, check_positive, check_range, from_mapping

#: Objectives understood by :func:`lpvlane.synthesis.lmi.build_problem`.
OBJECTIVES: tuple[str, ...] = ("guaranteed-cost", "max-gamma", "hinf", "feasibility")
#: Vertex sets of the ``lpv-reduced-robust`` gain synthesis (``robust_vertex_set``).
ROBUST_VERTEX_SETS: tuple[str, ...] = ("reduced", "residual-box")
#: Solvers that may appear in ``SynthesisSettings.solvers`` (tried in order).
KNOWN_SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS", "CVXOPT", "MOSEK")


@dataclass(frozen=True)
class SynthesisSettings:
    """Settings of the robust polytopic state-feedback synthesis.

    Attributes
    ----------
    alpha : float
        Decay rate of the Lyapunov function, ``dV/dt <= -alpha V`` [1/s]; the state decays at
        ``alpha / 2``. Default 0.5 1/s, common to all designs: on the default data the
        overbounding 32-vertex ``lpv-full`` box certifies only up to alpha_max ~ 0.94 1/s
        (``lpv-reduced`` ~ 1.2, ``lti`` ~ 2.7, all with the default gain bound), so a common
        value below 0.94 is needed for the comparison to use identical settings.
    gamma : float
        Perturbation bound ``||g|| <= gamma ||x||`` the design must tolerate [1/s] (objectives
        other than ``max-gamma``; for ``max-gamma`` it is the smallest acceptable value).
        The norm is taken in the scaled state, ``||D^-1 g|| <= gamma ||D^-1 x||`` with
        ``D = diag(state_scale)`` (the theorem applied in scaled coordinates; ``state_scale`` of
        ones gives the paper's literal Euclidean norm). Default 0.05 1/s: the unstructured bound
        is very conservative, and at alpha = 1 the reduced design stays feasible only for gamma
        up to about 0.1-0.15. Compare with ``gamma_required`` reported from the data.
    objective : str
        ``"guaranteed-cost"`` (default): minimise the LQ cost bound ``J <= x0' P x0`` averaged
        over the initial-state ellipsoid; the Bryson weights below make the gains LQ-like and
        realistic and the optimum is unique. ``"max-gamma"``: bisection for the largest gamma at
        ``alpha``, then a design at ``gamma_backoff * gamma_max``. ``"hinf"``: minimise the
        L2 gain from the disturbance varphi to e_yL. ``"feasibility"``: only the normalisation
        and the smallest invariant ellipsoid (trace of ``D^-1 Q D^-1``) fix the gains.
    state_scale : tuple of 4 floats
        Semi-axes ``D`` of the ellipsoid of initial states ``{x : x' D^-2 x <= 1}`` that the
        certified invariant ellipsoid ``{x : x' P x <= 1}`` must contain (``Q >= D^2``; this is
        also the normalisation that removes the homogeneity of the LMIs). Default
        ``(1.0 m, 0.5 m/s, 0.05 rad, 0.05 rad/s)``.
    gain_bound_rad : float or None
        Largest steering angle ``|delta| = |K(theta) x|`` allowed on that invariant ellipsoid
        [rad] (Boyd et al. 1994, sec. 7.2.3); ``None`` disables the bound. Default 0.5 rad, so
        ``|K[0]| <= 0.5 rad/m``. The ellipsoid is much larger than the states met in driving,
        so the bound is conservative: with 0.1 rad the certified gains were so small
        (|K[0]| ~ 0.01 rad/m) that every design left the lane on the 80 m curve by metres;
        with 0.5 rad the simulated steering stays below 0.04 rad on the interchange.
    cost_state_weights : tuple of 4 floats
        Diagonal LQ state weight ``W`` of ``J = int x'Wx + R delta^2 dt``. Default: Bryson's rule
        ``1 / (n x_max^2)`` with ``x_max = (0.316 m, 1 m/s, 0.1 rad, 0.2 rad/s)`` (a lane-keeping
        offset allowance of about 0.3 m), times 0.01 so that the cost bound
        ``J <= x0'Px0 <= 1`` implied by ``Q >= D^2`` does not bind.
    cost_input_weight : float
        LQ input weight ``R`` [1/rad^2]. Default ``0.01 / 0.1^2 = 1`` (Bryson, u_max 0.1 rad).
    hinf_channel : str
        Output of the H-infinity objective; only ``"e_yL"``.
    lmi_margin : float
        Strictness of the synthesis LMIs, ``L <= -lmi_margin I`` (Q form, Q >= I) [-]. Default 1e-3.
    certificate_margin : float
        The numpy certificate requires ``max eig(Phi) <= -certificate_margin`` after scaling
        ``(P, tau)`` to ``lambda_max(P) = 1`` [-]. Default 1e-10.
    min_eig_p : float
        Smallest acceptable ``lambda_min(P) / lambda_max(P)`` [-]. Default 1e-10.
    solvers : tuple of str
        CVXPY solvers tried in order when one fails (``SolverError``). Default
        ``("CLARABEL", "SCS")``: Clarabel was reliable on every case; SCS is only a fallback.
    solver_tol : float
        Feasibility/optimality tolerance passed to the solver [-]. Default 1e-7.
    scs_max_iters : int
        Iteration cap of SCS. Default 20000.
    alpha_search_max : float
        Upper end of the bisection for ``alpha_max`` [1/s]. Default 20 (closed-loop poles
        faster than ~10-15 rad/s are unrealistic for the steering actuator anyway).
    gamma_search_max : float
        Upper end of the bisection for ``gamma_max`` [1/s]. Default 50.
    bisection_rel_tol : float
        Relative width at which the bisections stop [-]. Default 0.05.
    gamma_backoff : float
        ``max-gamma`` designs at ``gamma_backoff * gamma_max`` (0 < b < 1) to keep a margin.
        Default 0.9.
    robust_cost_state_weights, robust_cost_input_weight : 4 floats, float
        LQ weights of the robust designs (``lti-robust``, ``lpv-reduced-robust``,
        ``lpv-full-robust``; :meth:`robust`). Default ``(0.025, 0.003, 0.25, 0.0625)`` and 1:
        the paper mode's with the de_y weight 0.003 (paper 0.0025; de_y is the one state no
        sensor measures: the estimator's alpha-beta rate from the 20 Hz camera). Sessions
        11-16 used 0.001 (chosen on ROBUST's development set when every controller shared
        one preview, docs/synthesis.md section 11). Since each design drives with its own
        preview (section 19) 0.003 is better: design manoeuvres of the BMW's
        lpv-reduced-robust, geo-mean RMS e_y 1.59 vs 1.71 mm (0.005 1.71, 0.01 2.66), and on
        the fresh validation suite 7 (45 scenarios, run once per weight) lpv-reduced-robust's
        own geo-mean RMS -9.9 %, lti-robust's +4.9 %, more than 10 % worse than the best
        baseline 5 -> 1 (docs/synthesis.md section 20, which also gives the comparison with
        lti-robust kept at 0.001). More de_y weight damps the 90 km/h loop but slows the
        curve tracking (0.01: R 80 m +61 %).
    lqr_state_weights, lqr_input_weight : 4 floats, float
        Q and R of the ``lqr-scheduled`` baseline. Default ``(1, 0.1, 10, 0.1)`` and 500
        (the latency probe's LQR).
    control_rate_hz : float
        Control rate of the discrete delay-margin model [Hz], [10, 1000]. Default 100 Hz (the
        loop's default).
    actuator_time_constant_s : float
        First-order steering-actuator lag of the delay-margin model [s], [0, 1]. Default 0.05 s,
        the plant's ``vehicle.steer_time_constant_s`` of bmw_320i: the certified margin is then
        about the plant that is simulated (issue #10 suggested 0.1 s; a slower actuator can be
        certified by setting it).
    delay_margin_max_s : float
        Upper end of the delay-margin bisection [s], [0, 0.5]; 0 disables the analysis.
        Default 0.2 s (the LMI grows with the delay line: 25 states at 0.2 s).
    delay_margin_max_vertices : int
        Vertex sets larger than this get the per-vertex (frozen) margins only, without the
        polytopic LMI (its cost grows with vertices x delay states). Default 8.
    robust_vertex_set : str
        Vertex set of the ``lpv-reduced-robust`` gains: ``"reduced"`` (default; the reduced
        polytope, as the paper's ``lpv-reduced``) or ``"residual-box"`` (the eta polytope x
        PCA-residual box of :func:`lpvlane.synthesis.residual.design_robust`, when data are
        given). Measured on ROBUST's development set (docs/synthesis.md section 11): the
        residual box forces gains 2-3 times larger (e_yL gain -0.2 to -0.3 rad/m, heading gain
        about -1) with 20-30 ms per-vertex delay margins and 40-70 % more RMS e_y.
    compensated_latency_s : float
        Camera latency the loop's lane estimator compensates (its ASSUMED latency,
        :mod:`lpvlane.control.estimator`) in the compensated-loop delay margin
        (:func:`lpvlane.synthesis.ffloop.compensated_delay_margin_steps`) [s], [0, 0.5].
        Default 0.1 s, the suites' camera latency. The margin is the largest TRUE latency
        every frozen vertex loop survives with this assumed one, searched up to
        ``compensated_latency_s + 2 delay_margin_max_s``.
    compensated_target_s : float
        True camera latency [s], [compensated_latency_s, 1], that every vertex loop of
        ``lpv-reduced-robust`` must survive (compensated model, frozen vertices, every true
        latency from the assumed one up to it). Default 0.15 s (issue #10's 150 ms).
    delay_redesigns : int
        When the target is missed, ``lpv-reduced-robust`` is designed again with the robust
        input weight doubled (smaller gains), at most this many times [0, 20]. Default 4.
    robust_reference : str
        Feed-forward state reference stored with ``lpv-reduced-robust`` (controller.json
        ``feedforward``, used by loops whose ``feedforward_tuning.reference`` is ``"design"``,
        the default): ``"scheduled"`` (default), ``"current"`` or ``"steady"``. Its gains make
        ``delta_ss - K x_ss`` vanish near 16 m/s (the feedback alone produces the steady
        steer), so with ``"steady"`` the previewed part of the command, and with it the
        preview, disappears at 50-65 km/h. ``"scheduled"`` reads the state reference
        ``preview_s + robust_reference_lead_s * clip(1 - rho, 0, 1)`` ahead of the car, with
        ``rho = (d1 - K x1) / d1`` computed online from the design's own gain and model
        (:func:`lpvlane.control.feedforward.scheduled_lead`); the steering stays at
        ``preview_s`` (docs/synthesis.md section 12 has the measurements).
    robust_reference_lead_s : float
        ``"scheduled"``: the largest extra lead [s], [0, 1]; ``"current"``: the lead itself.
        Default 0.1 s (of 0.1 / 0.15 s on ROBUST3's development set; a constant 0.2 s lead,
        ``"current"``, was the best constant).
    robust_stiffness_scale_min, robust_stiffness_scale_max : float
        Cornering-stiffness uncertainty of ``lpv-reduced-robust`` (``robust_vertex_set =
        "reduced"``): every vertex gain must meet the guaranteed-cost LMIs (common P) for the
        plant with both axle stiffnesses ``s`` times the scheduled (estimated) one, ``s`` in
        ``[min, max]`` (:class:`lpvlane.synthesis.stiffness_set.StiffnessProductSet`; stored in
        controller.json ``stiffness_uncertainty`` and re-checked by ``lpvlane verify`` on
        models rebuilt from the vehicle numbers). ``min`` in [0.5, 1], ``max`` in [1, 1.5];
        ``1, 1`` = the nominal design. Default ``0.85, 1``: the estimator corrects the
        stiffness only in steady cornering, so the tyres may be softer than scheduled
        (under-inflation, cold or new-tread tyres, a stiffness the vehicle data overstate);
        0.85 of 0.8 / 0.85 / 0.9 on ROBUST4's development set (0.8 costs nominal RMS e_y:
        larger gains; docs/synthesis.md section 13).
    camera_noise_m : float
        Design-time camera point-noise std [m], [0, 1] (the sensor the design is for; suites
        pass each scenario's ``sensing.camera_noise_m`` to the robust kinds). Default 0.
    robust_noise_min_m, robust_noise_de_y_scale_mps : float
        Camera-noise-aware robust designs (``lpv-reduced-robust``, ``lpv-full-robust``,
        ``lti-robust``): from ``camera_noise_m >= robust_noise_min_m`` (default 0.01 m, [0, 1])
        the normalisation scale of ``de_y`` (``state_scale[1]``) is raised to at least
        ``robust_noise_de_y_scale_mps`` (default 5 m/s, (0, 100]). ``de_y`` is the one state no
        sensor measures: the lane estimator differentiates the camera's offset, so its rate
        noise is about 5.5 x the camera noise (alpha-beta 0.7 / 0.25 at 20 Hz); the larger
        scale makes the initial-set normalisation and the gain bound see that range and
        shrinks the de_y gain where the design relies on it (BMW 59 km/h vertex: -0.034 ->
        -0.006). Noise-free designs are unchanged. 5 m/s is session 10's development-set
        choice (docs/synthesis.md section 13), checked in session 11 on 6 noisy scenarios of
        the standard and a held-out suite (section 14).
    robust_share_min : float or None
        Gentle-road gains of ``lpv-reduced-robust`` [-], [-1, 1], or None (off): after the
        guaranteed-cost solve, a second gain set whose e_yL gains are moved the least (scaled
        state, toward zero) such that the feed-forward's share of the steady steer
        ``rho = (d1 - K x1) / d1`` is at least this at every data point with a speed in
        ``robust_share_speed_mps``; ONE new P, tau certifies both sets (same alpha, gamma,
        stiffness set, gain bound; :mod:`lpvlane.synthesis.share_floor`), so the loop may blend
        them by the previewed lateral acceleration (``robust_share_ay_mps2``). Stored in
        controller.json ``gain_blend`` and re-checked by ``lpvlane verify``.
    robust_share_speed_mps : (float, float)
        Speed band [m/s] of the data points that carry the floor, ``0 <= low < high <= 100``.
        Default (15, 25): where the robust design's ``rho`` crosses zero (BMW data: -0.02 at
        16-18 m/s; -1.0 at 9 m/s, where the design wins with it, and > 1 above 24 m/s).
    robust_share_ay_mps2 : (float, float)
        Blend band [m/s^2] of the previewed lateral acceleration ``V^2 |kappa_p|``: the gentle
        gains below ``low``, the design's above ``high``, linear between (``0 <= low < high
        <= 100``). Default (1.0, 1.8).
    robust_yaw_gain_scale_min, robust_yaw_gain_scale_step : float
        Yaw-rate gain shaping of ``lpv-reduced-robust`` (:mod:`lpvlane.synthesis.yaw_shaping`):
        after the guaranteed-cost solve, each eta vertex's yaw-rate gain is multiplied by the
        smallest factor of the grid ``1, 1 - step, ..., min`` down to which the vertex keeps the
        compensated latency target (``compensated_target_s``), then ONE new P, tau certifies the
        shaped gains (same alpha, gamma, stiffness set, gain bound); stored in controller.json
        ``yaw_gain_shaping``. ``min`` in (0, 1] (1 = off, also for
        ``design_yaw_floor_candidates``), default 0.5; ``step`` in [0.01, 0.5],
        default 0.05. With the design preview on, ``design_yaw_floor_candidates`` replaces
        ``min`` by the floor the design manoeuvres choose; 0.5 is the floor of designs without
        it (``lpvlane reproduce``): shaping on / off was decided on the fresh validation8 suite,
        0.5 against 0.1 on validation9 (docs/synthesis.md section 21).
    design_yaw_floor_candidates : tuple of float
        Floors of the yaw-rate gain shaping that ``lpv-reduced-robust`` is designed with when
        ``design_preview`` is on (:func:`lpvlane.experiments.design.run_design`): one design
        per floor (replacing ``robust_yaw_gain_scale_min``), each driven through the design
        manoeuvres at its own preview; the one with the smallest geometric-mean RMS e_y is
        kept (controller.json ``yaw_gain_shaping.floor_choice``; its ``settings`` carry the
        chosen floor). 0-5 values in (0, 1]; empty = ``robust_yaw_gain_scale_min`` alone.
        Default (0.5, 0.1) (docs/synthesis.md section 21).
    robust_yaw_observer_gain : float or None
        Yaw-rate disturbance observer stored with ``lpv-reduced-robust`` (controller.json
        ``yaw_observer``, :mod:`lpvlane.control.yaw_observer`): 1 = the full correction of the
        yaw deficit, [0, 10], or None (default: none; opt-in, docs/synthesis.md section 16).
    robust_yaw_observer_dead_band, robust_yaw_observer_tau_s : float
        Its dead band relative to the yaw rate [0, 1] and filter time constant [s], [0.01, 5].
    robust_yaw_observer_authority : float
        Its largest correction as a share of the model's yaw rate, [0, 1]. Default 0.1.
    design_preview : bool
        Choose each design's own curvature preview at design time (default True): the design
        is driven on its design vehicle's full plant through the fixed manoeuvres of
        :mod:`lpvlane.experiments.preview` at every ``design_preview_candidates_s`` and the
        preview with the smallest geometric-mean RMS e_y is stored in controller.json
        ``feedforward.preview_s`` (with the measurements in ``feedforward.preview``); loops
        use it with ``[loop.feedforward_tuning] preview_source = "design"`` (their default).
        Every kind, the baselines included (the preview compensates each closed loop's own
        lag, docs/synthesis.md section 19); about 3-5 s of simulation per design, apart from
        the LMI synthesis time. ``lpvlane reproduce`` turns it off: the paper's loop has no
        feed-forward.
    design_preview_candidates_s : tuple of float
        The previews tried [s], 1-20 distinct values in [0, 2].
    """

    alpha: float = 0.5
    gamma: float = 0.05
    objective: str = "guaranteed-cost"
    state_scale: tuple[float, float, float, float] = (1.0, 0.5, 0.05, 0.05)
    gain_bound_rad: float | None = 0.5
    cost_state_weights: tuple[float, float, float, float] = (0.025, 0.0025, 0.25, 0.0625)
    cost_input_weight: float = 1.0
    hinf_channel: str = "e_yL"
    lmi_margin: float = 1e-3
    certificate_margin: float = 1e-10
    min_eig_p: float = 1e-10
    solvers: tuple[str, ...] = ("CLARABEL", "SCS")
    solver_tol: float = 1e-7
    scs_max_iters: int = 20000
    alpha_search_max: float = 20.0
    gamma_search_max: float = 50.0
    bisection_rel_tol: float = 0.05
    gamma_backoff: float = 0.9
    robust_cost_state_weights: tuple[float, float, float, float] = (0.025, 0.003, 0.25, 0.0625)
    robust_cost_input_weight: float = 1.0
    lqr_state_weights: tuple[float, float, float, float] = (1.0, 0.1, 10.0, 0.1)
    lqr_input_weight: float = 500.0
    control_rate_hz: float = 100.0
    actuator_time_constant_s: float = 0.05
    delay_margin_max_s: float = 0.2
    delay_margin_max_vertices: int = 8
    robust_vertex_set: str = "reduced"
    compensated_latency_s: float = 0.1
    compensated_target_s: float = 0.15
    delay_redesigns: int = 4
    robust_reference: str = "scheduled"
    robust_reference_lead_s: float = 0.1
    robust_stiffness_scale_min: float = 0.85
    robust_stiffness_scale_max: float = 1.0
    camera_noise_m: float = 0.0
    robust_noise_min_m: float = 0.01
    robust_noise_de_y_scale_mps: float = 5.0
    robust_share_min: float | None = 0.3
    robust_share_speed_mps: tuple[float, float] = (15.0, 25.0)
    robust_share_ay_mps2: tuple[float, float] = (1.0, 1.8)
    robust_yaw_gain_scale_min: float = 0.5
    robust_yaw_gain_scale_step: float = 0.05
    design_yaw_floor_candidates: tuple[float, ...] = (0.5, 0.1)
    robust_yaw_observer_gain: float | None = None
    robust_yaw_observer_dead_band: float = 0.02
    robust_yaw_observer_tau_s: float = 0.3
    robust_yaw_observer_authority: float = YAW_OBSERVER_AUTHORITY_DEFAULT
    design_preview: bool = True
    design_preview_candidates_s: tuple[float, ...] = (0.05, 0.075, 0.1, 0.125, 0.15, 0.175,
                                                      0.2, 0.25)
    notes: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        ctx = "SynthesisSettings"
        check_range("alpha", self.alpha, 0.0, 1e3, context=ctx)
        check_range("gamma", self.gamma, 0.0, 1e3, context=ctx)
        check_choice("objective", self.objective, OBJECTIVES, context=ctx)
        # Tuples may arrive as lists from TOML/JSON: store tuples so the object stays hashable.
        for name in ("state_scale", "cost_state_weights", "robust_cost_state_weights",
                     "lqr_state_weights"):
            val = tuple(float(v) for v in getattr(self, name))
            if len(val) != 4:
                raise ParameterError(name, getattr(self, name), "4 numbers (one per state)", ctx)
            for v in val:
                if name == "state_scale":
                    check_positive(name, v, context=ctx)
                else:
                    check_range(name, v, 0.0, 1e12, context=ctx)
            object.__setattr__(self, name, val)
        if self.gain_bound_rad is not None:
            check_range("gain_bound_rad", self.gain_bound_rad, 0.0, 1.5, low_open=True,
                        context=ctx)
        check_range("cost_input_weight", self.cost_input_weight, 0.0, 1e12, low_open=True,
                    context=ctx)
        check_choice("hinf_channel", self.hinf_channel, ("e_yL",), context=ctx)
        check_range("lmi_margin", self.lmi_margin, 0.0, 1.0, context=ctx)
        check_range("certificate_margin", self.certificate_margin, 0.0, 1.0, context=ctx)
        check_range("min_eig_p", self.min_eig_p, 0.0, 1.0, context=ctx)
        solvers = tuple(str(s).upper() for s in self.solvers)
        if not solvers:
            raise ParameterError("solvers", self.solvers, "a non-empty list", ctx)
        for s in solvers:
            check_choice("solvers", s, KNOWN_SOLVERS, context=ctx)
        object.__setattr__(self, "solvers", solvers)
        check_range("solver_tol", self.solver_tol, 0.0, 1e-2, low_open=True, context=ctx)
        check_int("scs_max_iters", self.scs_max_iters, 100, 10_000_000, context=ctx)
        check_range("alpha_search_max", self.alpha_search_max, 0.0, 1e4, low_open=True,
                    context=ctx)
        check_range("gamma_search_max", self.gamma_search_max, 0.0, 1e4, low_open=True,
                    context=ctx)
        check_range("bisection_rel_tol", self.bisection_rel_tol, 1e-6, 0.5, context=ctx)
        check_range("gamma_backoff", self.gamma_backoff, 0.0, 1.0, low_open=True,
                    high_open=True, context=ctx)
        for name in ("robust_cost_input_weight", "lqr_input_weight"):
            check_range(name, getattr(self, name), 0.0, 1e12, low_open=True, context=ctx)
        check_range("control_rate_hz", self.control_rate_hz, 10.0, 1000.0, context=ctx)
        check_range("actuator_time_constant_s", self.actuator_time_constant_s, 0.0, 1.0,
                    context=ctx)
        check_range("delay_margin_max_s", self.delay_margin_max_s, 0.0, 0.5, context=ctx)
        check_int("delay_margin_max_vertices", self.delay_margin_max_vertices, 0, 1024,
                  context=ctx)
        check_choice("robust_vertex_set", self.robust_vertex_set, ROBUST_VERTEX_SETS,
                     context=ctx)
        check_range("compensated_latency_s", self.compensated_latency_s, 0.0, 0.5, context=ctx)
        check_range("compensated_target_s", self.compensated_target_s,
                    self.compensated_latency_s, 1.0, context=ctx)
        check_int("delay_redesigns", self.delay_redesigns, 0, 20, context=ctx)
        check_choice("robust_reference", self.robust_reference,
                     ("steady", "current", "scheduled"), context=ctx)
        check_range("robust_reference_lead_s", self.robust_reference_lead_s, 0.0, 1.0,
                    context=ctx)
        check_range("robust_stiffness_scale_min", self.robust_stiffness_scale_min, 0.5, 1.0,
                    context=ctx)
        check_range("robust_stiffness_scale_max", self.robust_stiffness_scale_max, 1.0, 1.5,
                    context=ctx)
        check_range("camera_noise_m", self.camera_noise_m, 0.0, 1.0, context=ctx)
        check_range("robust_noise_min_m", self.robust_noise_min_m, 0.0, 1.0, context=ctx)
        check_range("robust_noise_de_y_scale_mps", self.robust_noise_de_y_scale_mps, 0.0, 100.0,
                    low_open=True, context=ctx)
        if self.robust_share_min is not None:
            check_range("robust_share_min", self.robust_share_min, -1.0, 1.0, context=ctx)
        for name, what in (("robust_share_speed_mps", "speeds [m/s]"),
                           ("robust_share_ay_mps2", "accelerations [m/s^2]")):
            band = getattr(self, name)
            if (not isinstance(band, (tuple, list)) or len(band) != 2
                    or not all(isinstance(b, (int, float)) and not isinstance(b, bool)
                               for b in band)
                    or not (0.0 <= band[0] < band[1] <= 100.0)):
                raise ParameterError(name, band, f"two {what} with 0 <= low < high <= 100", ctx)
            object.__setattr__(self, name, (float(band[0]), float(band[1])))
        check_range("robust_yaw_gain_scale_min", self.robust_yaw_gain_scale_min, 0.0, 1.0,
                    low_open=True, context=ctx)
        check_range("robust_yaw_gain_scale_step", self.robust_yaw_gain_scale_step, 0.01, 0.5,
                    context=ctx)
        cands = self.design_yaw_floor_candidates
        if (not isinstance(cands, (tuple, list)) or len(cands) > 5
                or not all(isinstance(c, numbers.Real) and not isinstance(c, bool)
                           and 0.0 < float(c) <= 1.0 for c in cands)):
            raise ParameterError("design_yaw_floor_candidates", cands,
                                 "0-5 numbers in (0, 1]", ctx)
        object.__setattr__(self, "design_yaw_floor_candidates", tuple(float(c) for c in cands))
        if self.robust_yaw_observer_gain is not None:
            check_range("robust_yaw_observer_gain", self.robust_yaw_observer_gain, 0.0, 10.0,
                        context=ctx)
        check_range("robust_yaw_observer_dead_band", self.robust_yaw_observer_dead_band, 0.0,
                    1.0, context=ctx)
        check_range("robust_yaw_observer_tau_s", self.robust_yaw_observer_tau_s, 0.01, 5.0,
                    context=ctx)
        check_range("robust_yaw_observer_authority", self.robust_yaw_observer_authority, 0.0,
                    1.0, context=ctx)
        if not isinstance(self.design_preview, bool):
            raise ParameterError("design_preview", self.design_preview, "true or false", ctx)
        cand = self.design_preview_candidates_s
        if (not isinstance(cand, (tuple, list)) or not 1 <= len(cand) <= 20
                or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in cand)
                or len(set(float(c) for c in cand)) != len(cand)):
            raise ParameterError("design_preview_candidates_s", cand,
                                 "1-20 distinct numbers in [0, 2] s", ctx)
        for c in cand:
            check_range("design_preview_candidates_s", float(c), 0.0, 2.0, context=ctx)
        object.__setattr__(self, "design_preview_candidates_s",
                           tuple(sorted(float(c) for c in cand)))

    def noise_aware(self) -> bool:
        """True if the robust designs are for a noisy camera (``camera_noise_m >=
        robust_noise_min_m``, with some noise)."""
        return self.camera_noise_m > 0.0 and self.camera_noise_m >= self.robust_noise_min_m

    def robust(self) -> "SynthesisSettings":
        """The settings of the robust designs: the robust LQ weights in place of the paper's,
        and for a noisy camera (:meth:`noise_aware`) the de_y normalisation scale raised to
        ``robust_noise_de_y_scale_mps``."""
        scale = self.state_scale
        if self.noise_aware():
            scale = (scale[0], max(scale[1], self.robust_noise_de_y_scale_mps), scale[2], scale[3])
        return dataclasses.replace(self, cost_state_weights=self.robust_cost_state_weights,
                                   cost_input_weight=self.robust_cost_input_weight,
                                   state_scale=scale)

    def replace(self, **changes: Any) -> "SynthesisSettings":
        """Validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (tuples as lists), as stored in ``controller.json``."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "notes"}
        for k, v in out.items():
            if isinstance(v, tuple):
                out[k] = list(v)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], context: str = "synthesis settings"
                  ) -> "SynthesisSettings":
        """Build from a mapping (e.g. a TOML ``[synthesis]`` table); unknown keys are an error."""
        return from_mapping(cls, dict(data), context=context)
