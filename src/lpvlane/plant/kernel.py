"""Compiled right-hand side and fixed-step integrators of the full-vehicle plant.

Everything here is numba ``@njit(cache=True)`` code working on flat float64 arrays so the inner
loop runs without Python: the state ``x`` (layout :data:`STATE_NAMES`), a parameter vector ``p``
(layout ``P_*`` below, packed by :func:`lpvlane.plant.model.pack_params`) and the tyre
coefficient array ``c`` of :meth:`lpvlane.vehicle.tyre.TyreParams.as_array`.

Wheel order everywhere: FL, FR, RL, RR (ISO 8855: y to the left, so FL/RL sit at +T/2).
The equations are written out in ``docs/plant.md``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lpvlane.vehicle.tyre import cornering_stiffness_scalar, forces_combined4
from lpvlane.plant import _numba_cache  # noqa: F401  (cache stamps cover inlined kernels)

#: State layout.
STATE_NAMES: tuple[str, ...] = (
    "x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "yaw_rate_radps", "roll_rad", "roll_rate_radps",
    "omega_fl_radps", "omega_fr_radps", "omega_rl_radps", "omega_rr_radps", "steer_rad",
    "alpha_fl_rad", "alpha_fr_rad", "alpha_rl_rad", "alpha_rr_rad",
    "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr", "ax_lt_mps2", "ay_lt_mps2",
)
N_STATES = len(STATE_NAMES)
(S_X, S_Y, S_PSI, S_VX, S_VY, S_R, S_PHI, S_PHID, S_OMEGA, _o2, _o3, _o4, S_DELTA,
 S_ALPHA, _a2, _a3, _a4, S_KAPPA, _k2, _k3, _k4, S_AXLT, S_AYLT) = range(N_STATES)

#: Parameter-vector layout (see ``pack_params``).
PARAM_NAMES: tuple[str, ...] = (
    "m", "iz", "lf", "lr", "tf", "tr", "h_cg", "m_s", "h_rc", "h_ra", "k_roll_f", "k_roll_r",
    "c_roll", "ix_axis", "r_w", "i_w", "steer_max", "steer_rate_max", "tau_steer",
    "brake_front", "drive_front", "drag_coeff", "f_rr", "m_uf", "m_ur", "h_u", "fz_f0", "fz_r0",
    "sigma_y", "sigma_x", "tau_lt", "steer_mode", "v_eps", "min_speed", "max_roll",
    "max_yaw_rate", "max_sideslip", "g", "relax", "tyre_lanes",
)
N_PARAMS = len(PARAM_NAMES)
(P_M, P_IZ, P_LF, P_LR, P_TF, P_TR, P_HCG, P_MS, P_HRC, P_HRA, P_KF, P_KR, P_CROLL, P_IXA,
 P_RW, P_IW, P_SMAX, P_SRMAX, P_TAUS, P_BF, P_DF, P_DRAG, P_FRR, P_MUF, P_MUR, P_HU, P_FZF0,
 P_FZR0, P_SIGY, P_SIGX, P_TAULT, P_SMODE, P_VEPS, P_VMIN, P_MAXROLL, P_MAXR, P_MAXBETA, P_G,
 P_RELAX, P_LANES) = range(N_PARAMS)

#: Auxiliary outputs written by :func:`rhs` (readout).
AUX_NAMES: tuple[str, ...] = (
    "fz_fl_n", "fz_fr_n", "fz_rl_n", "fz_rr_n", "alpha_fl_rad", "alpha_fr_rad", "alpha_rl_rad",
    "alpha_rr_rad", "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr", "fx_fl_n", "fx_fr_n",
    "fx_rl_n", "fx_rr_n", "fy_fl_n", "fy_fr_n", "fy_rl_n", "fy_rr_n", "ax_mps2", "ay_mps2",
    "cf_axle_nprad", "cr_axle_nprad", "steer_rate_radps",
)
N_AUX = len(AUX_NAMES)
A_FZ, A_ALPHA, A_KAPPA, A_FX, A_FY = 0, 4, 8, 12, 16
A_AX, A_AY, A_CF, A_CR, A_SRATE = 20, 21, 22, 23, 24
#: Lanes of the four-tyre call: the readout is followed by a scratch block of 5 x LANES_MAX
#: (F_z, alpha, kappa, F_x, F_y per lane); allocate ``aux`` with AUX_SIZE entries.
LANES_MAX = 8
A_LANES = N_AUX
AUX_SIZE = N_AUX + 5 * LANES_MAX

#: Status codes returned by the integrators.
OK, ERR_SPEED, ERR_NONFINITE, ERR_ROLL, ERR_YAW, ERR_SIDESLIP = 0, 1, 2, 3, 4, 5


@numba.njit(cache=True, error_model="numpy")
def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@numba.njit(cache=True, error_model="numpy")
def rhs(x: np.ndarray, u_steer: float, u_fx: float, p: np.ndarray, c: np.ndarray,
        dx: np.ndarray, aux: np.ndarray, with_stiffness: bool) -> None:
    """Time derivative ``dx`` of the state ``x`` for ZOH inputs; fills ``aux`` (readout).

    ``u_steer`` is the steering-angle command [rad] (``steer_mode = 0``, first-order lag) or the
    steering-rate command [rad/s] (``steer_mode = 1``, as CommonRoad's MB); ``u_fx`` is the
    demanded total longitudinal force [N] (positive drive, negative brake).
    """
    vx = x[S_VX]
    vy = x[S_VY]
    r = x[S_R]
    phi = x[S_PHI]
    phid = x[S_PHID]
    delta = x[S_DELTA]
    m = p[P_M]
    g = p[P_G]
    lf = p[P_LF]
    lr = p[P_LR]
    tf = p[P_TF]
    tr = p[P_TR]
    rw = p[P_RW]
    veps = p[P_VEPS]

    # --- steering actuator: lag (or rate input) with rate and angle limits -----------------
    smax = p[P_SMAX]
    srmax = p[P_SRMAX]
    if p[P_SMODE] < 0.5:
        cmd = _clip(u_steer, -smax, smax)
        drate = _clip((cmd - delta) / p[P_TAUS], -srmax, srmax)
    else:
        drate = _clip(u_steer, -srmax, srmax)
    if (delta >= smax and drate > 0.0) or (delta <= -smax and drate < 0.0):
        drate = 0.0
    aux[A_SRATE] = drate

    # --- vertical loads: static + longitudinal + lateral (sprung via roll, unsprung, geometric)
    # The accelerations used for load transfer are first-order lagged states (ax_lt, ay_lt):
    # this stands in for pitch/suspension dynamics and breaks the algebraic loop
    # F_z -> F_x -> a_x -> F_z without an iteration inside the right-hand side.
    ax_lt = x[S_AXLT]
    ay_lt = x[S_AYLT]
    wb = lf + lr
    dfz_long = m * p[P_HCG] * ax_lt / wb
    ms_f = p[P_MS] * lr / wb
    ms_r = p[P_MS] * lf / wb
    kf = p[P_KF]
    kr = p[P_KR]
    ksum = kf + kr
    cr_f = p[P_CROLL] * kf / ksum
    cr_r = p[P_CROLL] * kr / ksum
    dfz_lat_f = ((kf * phi + cr_f * phid) + ms_f * p[P_HRA] * ay_lt
                 + p[P_MUF] * p[P_HU] * ay_lt) / tf
    dfz_lat_r = ((kr * phi + cr_r * phid) + ms_r * p[P_HRA] * ay_lt
                 + p[P_MUR] * p[P_HU] * ay_lt) / tr
    # phi > 0 and a_y > 0 (left turn) load the RIGHT wheels (FR, RR).
    fz0 = 0.5 * (p[P_FZF0] - dfz_long)
    fz1 = 0.5 * (p[P_FZR0] + dfz_long)
    aux[A_FZ + 0] = max(fz0 - dfz_lat_f, 0.0)
    aux[A_FZ + 1] = max(fz0 + dfz_lat_f, 0.0)
    aux[A_FZ + 2] = max(fz1 - dfz_lat_r, 0.0)
    aux[A_FZ + 3] = max(fz1 + dfz_lat_r, 0.0)

    # --- wheel torques from the demanded force ---------------------------------------------
    if u_fx >= 0.0:
        tq_f = 0.5 * p[P_DF] * u_fx * rw
        tq_r = 0.5 * (1.0 - p[P_DF]) * u_fx * rw
        is_brake = False
    else:
        tq_f = 0.5 * p[P_BF] * u_fx * rw
        tq_r = 0.5 * (1.0 - p[P_BF]) * u_fx * rw
        is_brake = True

    cdel = math.cos(delta)
    sdel = math.sin(delta)
    sum_fx = 0.0
    sum_fy = 0.0
    sum_mz = 0.0
    relax = p[P_RELAX] > 0.5
    # (1) slips of the four wheels into aux, (2) the four tyres in one vectorised call,
    # (3) forces into the body frame and the wheel-spin equations.
    for i in range(4):
        front = i < 2
        side = 1.0 if (i % 2) == 0 else -1.0
        xi = lf if front else -lr
        yi = side * 0.5 * (tf if front else tr)
        # wheel-centre velocity in the body frame, then in the wheel frame
        vxi = vx - r * yi
        vyi = vy + r * xi
        if front:
            vl = vxi * cdel + vyi * sdel
            vt = -vxi * sdel + vyi * cdel
        else:
            vl = vxi
            vt = vyi
        avl = max(abs(vl), veps)
        vslip = x[S_OMEGA + i] * rw - vl
        if relax:
            # Transient slip (Pacejka's first-order relaxation): sigma * d(slip)/dt
            # + |V| * slip = slip velocity. Written this way there is no division by the
            # speed, so the wheel-spin eigenvalue no longer grows like 1/V at low speed.
            alpha = x[S_ALPHA + i]
            kappa = x[S_KAPPA + i]
            dx[S_ALPHA + i] = (-vt - avl * alpha) / p[P_SIGY]
            dx[S_KAPPA + i] = (vslip - avl * kappa) / p[P_SIGX]
        else:
            alpha = -math.atan(vt / avl)
            kappa = vslip / avl
            dx[S_ALPHA + i] = 0.0
            dx[S_KAPPA + i] = 0.0
        aux[A_ALPHA + i] = alpha
        aux[A_KAPPA + i] = kappa
    # The four tyres in one vectorised call over ``nl`` lanes: 4, or 8 (the wheels twice) where
    # LLVM vectorises 8 doubles at a time (AVX-512), which leaves a 4-trip loop scalar; see
    # tyre_lanes() in lpvlane.plant.model. The extra lanes are copies and are discarded.
    nl = int(p[P_LANES])
    lz = A_LANES
    la = lz + LANES_MAX
    lk = la + LANES_MAX
    lx = lk + LANES_MAX
    ly = lx + LANES_MAX
    for i in range(nl):
        j = i & 3
        aux[lz + i] = aux[A_FZ + j]
        aux[la + i] = aux[A_ALPHA + j]
        aux[lk + i] = aux[A_KAPPA + j]
    forces_combined4(c, aux[lz:lz + nl], aux[la:la + nl], aux[lk:lk + nl], aux[lx:lx + nl],
                     aux[ly:ly + nl])
    for i in range(4):
        aux[A_FX + i] = aux[lx + i]
        aux[A_FY + i] = aux[ly + i]
    for i in range(4):
        front = i < 2
        side = 1.0 if (i % 2) == 0 else -1.0
        xi = lf if front else -lr
        yi = side * 0.5 * (tf if front else tr)
        fz = aux[A_FZ + i]
        fxw = aux[A_FX + i]
        fyw = aux[A_FY + i]
        if front:
            fxb = fxw * cdel - fyw * sdel
            fyb = fxw * sdel + fyw * cdel
            tq = tq_f
        else:
            fxb = fxw
            fyb = fyw
            tq = tq_r
        sum_fx += fxb
        sum_fy += fyb
        sum_mz += xi * fyb - yi * fxb
        # Brake and rolling-resistance torques oppose the spin; the saturation near omega = 0
        # keeps a locked wheel at rest instead of spinning it backwards.
        omega = x[S_OMEGA + i]
        spin_sign = _clip(omega * rw / 0.1, -1.0, 1.0)
        t_rr = p[P_FRR] * fz * rw * spin_sign
        if is_brake:
            tq = tq * spin_sign
        dx[S_OMEGA + i] = (tq - rw * fxw - t_rr) / p[P_IW]

    drag = p[P_DRAG] * vx * abs(vx)
    sum_fx -= drag
    ax = sum_fx / m
    ay = sum_fy / m
    aux[A_AX] = ax
    aux[A_AY] = ay

    cpsi = math.cos(x[S_PSI])
    spsi = math.sin(x[S_PSI])
    dx[S_X] = vx * cpsi - vy * spsi
    dx[S_Y] = vx * spsi + vy * cpsi
    dx[S_PSI] = r
    dx[S_VX] = ax + r * vy
    dx[S_VY] = ay - r * vx
    dx[S_R] = sum_mz / p[P_IZ]
    # 1-DOF roll about the roll axis (lpvlane.conventions): I phi'' = m_s h (a_y + g sin phi)
    # - K phi - C phi'.
    dx[S_PHI] = phid
    dx[S_PHID] = (p[P_MS] * p[P_HRC] * (ay + g * math.sin(phi)) - ksum * phi
                  - p[P_CROLL] * phid) / p[P_IXA]
    dx[S_DELTA] = drate
    tau = p[P_TAULT]
    dx[S_AXLT] = (ax - ax_lt) / tau
    dx[S_AYLT] = (ay - ay_lt) / tau
    if with_stiffness:
        axle_stiffness(c, aux)


@numba.njit(cache=True, error_model="numpy")
def axle_stiffness(c: np.ndarray, aux: np.ndarray) -> None:
    """Axle cornering stiffnesses ``aux[A_CF]``, ``aux[A_CR]`` [N/rad] from the wheel loads
    ``aux[A_FZ:]`` that :func:`rhs` wrote."""
    aux[A_CF] = (cornering_stiffness_scalar(c, aux[A_FZ + 0])
                 + cornering_stiffness_scalar(c, aux[A_FZ + 1]))
    aux[A_CR] = (cornering_stiffness_scalar(c, aux[A_FZ + 2])
                 + cornering_stiffness_scalar(c, aux[A_FZ + 3]))


@numba.njit(cache=True, error_model="numpy")
def check_state(x: np.ndarray, p: np.ndarray) -> int:
    """Status code of a state: speed below the minimum, non-finite, or diverged."""
    for j in range(x.shape[0]):
        if not math.isfinite(x[j]):
            return ERR_NONFINITE
    if x[S_VX] < p[P_VMIN]:
        return ERR_SPEED
    if abs(x[S_PHI]) > p[P_MAXROLL]:
        return ERR_ROLL
    if abs(x[S_R]) > p[P_MAXR]:
        return ERR_YAW
    if abs(math.atan2(x[S_VY], x[S_VX])) > p[P_MAXBETA]:
        return ERR_SIDESLIP
    return OK


@numba.njit(cache=True, error_model="numpy")
def integrate(x: np.ndarray, u_steer: float, u_fx: float, n_sub: int, dt: float,
              method: int, p: np.ndarray, c: np.ndarray, work: np.ndarray,
              aux: np.ndarray) -> tuple[int, int]:
    """Advance ``x`` in place by ``n_sub`` fixed steps of ``dt`` with constant inputs.

    ``method`` 0 = classical RK4, 1 = Heun (RK2). ``work`` is a (6, N_STATES) scratch array so
    no memory is allocated per step. Returns ``(status, steps_done)``; on a non-zero status the
    state is left at the last good step.
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    xbak = work[5]
    n = x.shape[0]
    for s in range(n_sub):
        for j in range(n):
            xbak[j] = x[j]
        rhs(x, u_steer, u_fx, p, c, k1, aux, False)
        if method == 0:
            h2 = 0.5 * dt
            for j in range(n):
                xt[j] = x[j] + h2 * k1[j]
            rhs(xt, u_steer, u_fx, p, c, k2, aux, False)
            for j in range(n):
                xt[j] = x[j] + h2 * k2[j]
            rhs(xt, u_steer, u_fx, p, c, k3, aux, False)
            for j in range(n):
                xt[j] = x[j] + dt * k3[j]
            rhs(xt, u_steer, u_fx, p, c, k4, aux, False)
            h6 = dt / 6.0
            for j in range(n):
                x[j] += h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        else:
            for j in range(n):
                xt[j] = x[j] + dt * k1[j]
            rhs(xt, u_steer, u_fx, p, c, k2, aux, False)
            for j in range(n):
                x[j] += 0.5 * dt * (k1[j] + k2[j])
        status = check_state(x, p)
        if status != OK:
            # keep the last good state so the caller's log ends on finite numbers; the
            # offending state is left in work[4] for the error message
            for j in range(n):
                xt[j] = x[j]
                x[j] = xbak[j]
            return status, s
    return OK, n_sub


@numba.njit(cache=True, error_model="numpy")
def readout(x: np.ndarray, u_steer: float, u_fx: float, p: np.ndarray, c: np.ndarray,
            dx: np.ndarray, aux: np.ndarray) -> None:
    """Fill ``aux`` (including the axle cornering stiffness) at the state ``x``.

    The same ``rhs(..., False)`` specialisation as :func:`integrate` plus
    :func:`axle_stiffness` (= ``rhs(..., True)``, one compiled ``rhs`` instead of two).
    """
    rhs(x, u_steer, u_fx, p, c, dx, aux, False)
    axle_stiffness(c, aux)


@numba.njit(cache=True, error_model="numpy")
def simulate_open_loop(x: np.ndarray, steer: np.ndarray, fx: np.ndarray, n_sub: int, dt: float,
                       method: int, p: np.ndarray, c: np.ndarray, log: np.ndarray
                       ) -> tuple[int, int]:
    """Fully compiled run: ZOH inputs ``steer[k]``, ``fx[k]`` for control step k.

    ``log`` has shape (len(steer) + 1, N_STATES + N_AUX); row k holds state and readout at the
    start of control step k (row 0 = initial). Returns ``(status, control_steps_done)``.
    """
    work = np.empty((6, x.shape[0]))
    aux = np.zeros(AUX_SIZE)
    dxs = np.empty(x.shape[0])
    ns = x.shape[0]
    readout(x, steer[0], fx[0], p, c, dxs, aux)
    log[0, :ns] = x
    log[0, ns:] = aux[:N_AUX]
    for k in range(steer.shape[0]):
        status, _ = integrate(x, steer[k], fx[k], n_sub, dt, method, p, c, work, aux)
        if status != OK:
            return status, k
        kn = k + 1 if k + 1 < steer.shape[0] else k
        readout(x, steer[kn], fx[kn], p, c, dxs, aux)
        log[k + 1, :ns] = x
        log[k + 1, ns:] = aux[:N_AUX]
    return OK, steer.shape[0]


@numba.njit(cache=True, error_model="numpy")
def time_tyre_lanes(c: np.ndarray, nl: int, reps: int) -> float:
    """``reps`` four-tyre calls over ``nl`` lanes on varying slips (for ``tyre_lanes``)."""
    lanes = np.empty((5, LANES_MAX))
    for i in range(LANES_MAX):
        lanes[0, i] = 3000.0 + 200.0 * (i & 3)
        lanes[1, i] = 0.01 * ((i & 3) - 1.5)
        lanes[2, i] = 0.002 * ((i & 3) - 1.5)
    s = 0.0
    for r in range(reps):
        lanes[1, 0] = 1e-6 * (r & 15)
        forces_combined4(c, lanes[0, :nl], lanes[1, :nl], lanes[2, :nl], lanes[3, :nl],
                         lanes[4, :nl])
        s += lanes[3, 0] + lanes[4, 1]
    return s
