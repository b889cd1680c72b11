"""Magic Formula 5.2 (PAC2002) tyre: pure and combined slip, load dependency, cornering stiffness.

Sign conventions: lpvlane's slip angle ``alpha`` is positive when it produces a positive (leftward)
lateral force (see :mod:`lpvlane.conventions`). Pacejka's coefficient sets use the TYDEX/ISO
convention, where a positive slip angle ``alpha_t = atan(V_cy / |V_cx|)`` gives a negative force;
hence ``alpha_t = -alpha`` internally and the lateral force itself needs no sign change (both are
along the wheel's +y). Longitudinal slip ``kappa = (omega R - V_x) / |V_x|`` (positive when
driving) is the same in both. Camber is zero. Of the Magic Formula's scaling factors two are
used, both 1 by default: ``LMUY`` (lambda_muy, multiplies the lateral friction coefficient
mu_y wherever it appears in MF 5.2, i.e. the peak D_y, the vertical shift S_Vy and the
combined-slip S_Vyk) and ``LKYA``
(lambda_Kya, multiplies the cornering stiffness K_ya); all other lambda are one.

The numerics are plain scalar functions compiled with numba so the full-vehicle plant can call
them from its kernel; :class:`TyreParams` packs the coefficients into the array they read
(:meth:`TyreParams.as_array`), indexed by :data:`COEFFICIENT_NAMES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import numba
import numpy as np

from lpvlane.errors import ParameterError
from lpvlane.validation import check_choice, check_positive, check_range, from_mapping, read_toml

#: Order of the coefficients in :meth:`TyreParams.as_array`: the MF coefficients, the load-model
#: flag, then the scaling factors lambda_muy, lambda_Kya (appended last so that the older
#: layout's indices are unchanged).
COEFFICIENT_NAMES: tuple[str, ...] = (
    "FNOMIN",
    "PCX1", "PDX1", "PDX2", "PEX1", "PEX2", "PEX3", "PEX4", "PKX1", "PKX2", "PKX3",
    "PHX1", "PHX2", "PVX1", "PVX2",
    "PCY1", "PDY1", "PDY2", "PEY1", "PEY2", "PEY3", "PKY1", "PKY2", "PHY1", "PHY2",
    "PVY1", "PVY2",
    "RBX1", "RBX2", "RCX1", "REX1", "REX2", "RHX1",
    "RBY1", "RBY2", "RBY3", "RCY1", "REY1", "REY2", "RHY1", "RHY2",
    "RVY1", "RVY2", "RVY4", "RVY5", "RVY6",
    "LOAD_PROPORTIONAL",
    "LMUY", "LKYA",
)
_I = {name: i for i, name in enumerate(COEFFICIENT_NAMES)}
(FNOMIN, PCX1, PDX1, PDX2, PEX1, PEX2, PEX3, PEX4, PKX1, PKX2, PKX3, PHX1, PHX2, PVX1, PVX2,
 PCY1, PDY1, PDY2, PEY1, PEY2, PEY3, PKY1, PKY2, PHY1, PHY2, PVY1, PVY2,
 RBX1, RBX2, RCX1, REX1, REX2, RHX1, RBY1, RBY2, RBY3, RCY1, REY1, REY2, RHY1, RHY2,
 RVY1, RVY2, RVY4, RVY5, RVY6, LOAD_PROPORTIONAL, LMUY, LKYA) = range(len(COEFFICIENT_NAMES))

LOAD_MODELS: tuple[str, ...] = ("mf52", "proportional")


@dataclass(frozen=True)
class TyreParams:
    """Magic Formula 5.2 coefficient set (dimensionless unless noted).

    ``load_model = "proportional"`` drops every load-dependency term (``dfz = 0`` and
    ``K_y = PKY1 F_z``), which makes the lateral force exactly proportional to ``F_z`` as in the
    CommonRoad tyre; it exists for the peer comparison, not for design work.
    ``relax_lat_m`` / ``relax_long_m`` are first-order relaxation lengths [m] (0 disables).
    ``LMUY`` / ``LKYA`` are the Magic Formula's scaling factors lambda_muy (lateral friction)
    and lambda_Kya (cornering stiffness), in (0, 3], default 1 (see :meth:`scaled`).
    """

    name: str
    FNOMIN: float
    PCX1: float
    PDX1: float
    PKX1: float
    PCY1: float
    PDY1: float
    PKY1: float
    PDX2: float = 0.0
    PEX1: float = 0.0
    PEX2: float = 0.0
    PEX3: float = 0.0
    PEX4: float = 0.0
    PKX2: float = 0.0
    PKX3: float = 0.0
    PHX1: float = 0.0
    PHX2: float = 0.0
    PVX1: float = 0.0
    PVX2: float = 0.0
    PDY2: float = 0.0
    PEY1: float = 0.0
    PEY2: float = 0.0
    PEY3: float = 0.0
    PKY2: float = 2.0
    PHY1: float = 0.0
    PHY2: float = 0.0
    PVY1: float = 0.0
    PVY2: float = 0.0
    RBX1: float = 10.0
    RBX2: float = 0.0
    RCX1: float = 1.0
    REX1: float = 0.0
    REX2: float = 0.0
    RHX1: float = 0.0
    RBY1: float = 7.0
    RBY2: float = 0.0
    RBY3: float = 0.0
    RCY1: float = 1.0
    REY1: float = 0.0
    REY2: float = 0.0
    RHY1: float = 0.0
    RHY2: float = 0.0
    RVY1: float = 0.0
    RVY2: float = 0.0
    RVY4: float = 0.0
    RVY5: float = 0.0
    RVY6: float = 0.0
    UNLOADED_RADIUS: float = 0.31
    RELAX_LAT_M: float = 0.0
    RELAX_LONG_M: float = 0.0
    LMUY: float = 1.0
    LKYA: float = 1.0
    load_model: str = "mf52"

    def __post_init__(self) -> None:
        ctx = f"tyre '{self.name}'"
        check_positive("FNOMIN", self.FNOMIN, context=ctx)
        check_positive("PCX1", self.PCX1, context=ctx)
        check_positive("PCY1", self.PCY1, context=ctx)
        check_positive("PKY2", self.PKY2, context=ctx)
        check_choice("load_model", self.load_model, LOAD_MODELS, context=ctx)
        check_range("LMUY", self.LMUY, 0.0, 3.0, low_open=True, context=ctx)
        check_range("LKYA", self.LKYA, 0.0, 3.0, low_open=True, context=ctx)
        for f in fields(self):
            if f.name not in ("name", "load_model"):
                check_range(f.name, getattr(self, f.name), context=ctx)  # finite numbers
        if self.PDY1 * self.PKY1 <= 0:
            raise ParameterError("PDY1*PKY1", self.PDY1 * self.PKY1,
                                 "> 0 (PDY1 and PKY1 must share the TYDEX sign)", ctx)

    def as_array(self) -> np.ndarray:
        """Coefficients in :data:`COEFFICIENT_NAMES` order, for the compiled kernels."""
        vals = [float(getattr(self, n)) for n in COEFFICIENT_NAMES[:LOAD_PROPORTIONAL]]
        vals.append(1.0 if self.load_model == "proportional" else 0.0)
        vals += [float(self.LMUY), float(self.LKYA)]
        return np.asarray(vals, dtype=np.float64)

    def scaled(self, friction_scale: float = 1.0, stiffness_scale: float = 1.0) -> "TyreParams":
        """Copy with lambda_muy and lambda_Kya multiplied by the given factors (both > 0).

        ``friction_scale = 0.6`` is a 40 % lower lateral grip, ``stiffness_scale = 0.8`` a
        20 % lower cornering stiffness; the name records the change (``name*mu0.6*K0.8``).
        """
        import dataclasses

        fs = check_range("tyre_friction_scale", friction_scale, 0.0, 3.0, low_open=True,
                         context=f"tyre '{self.name}'")
        ks = check_range("tyre_stiffness_scale", stiffness_scale, 0.0, 3.0, low_open=True,
                         context=f"tyre '{self.name}'")
        if fs == 1.0 and ks == 1.0:
            return self
        tag = (f"*mu{fs:g}" if fs != 1.0 else "") + (f"*K{ks:g}" if ks != 1.0 else "")
        return dataclasses.replace(self, name=self.name + tag, LMUY=self.LMUY * fs,
                                   LKYA=self.LKYA * ks)

    @property
    def peak_friction(self) -> float:
        """Lateral friction coefficient mu_y = |PDY1| LMUY at the nominal load [-]."""
        return abs(self.PDY1) * self.LMUY

    def with_load_model(self, load_model: str) -> "TyreParams":
        """Copy with another load model (``"mf52"`` or ``"proportional"``)."""
        import dataclasses

        return dataclasses.replace(self, load_model=load_model)


def load_tyre(name_or_path: str | Path = "pac2002_205_60r15", **overrides: object) -> TyreParams:
    """Load a tyre coefficient preset by name or from a TOML path (keys as in :class:`TyreParams`)."""
    from lpvlane.vehicle.params import resolve_preset

    path = resolve_preset(name_or_path, "tyres")
    data = read_toml(path)
    data.update(overrides)
    return from_mapping(TyreParams, data, context=str(path))


# ---------------------------------------------------------------------------------------------
# Compiled scalar kernels. ``c`` is TyreParams.as_array().
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True, fastmath=False)
def _dfz(c: np.ndarray, fz: float) -> float:
    if c[LOAD_PROPORTIONAL] > 0.5:
        return 0.0
    return (fz - c[FNOMIN]) / c[FNOMIN]


@numba.njit(cache=True)
def _lateral_coeffs(c: np.ndarray, fz: float, dfz: float) -> tuple[float, float, float, float, float, float]:
    """B, C, D, E_base(+/-), SH, SV of the pure lateral force (TYDEX)."""
    cy = c[PCY1]
    mu_y = (c[PDY1] + c[PDY2] * dfz) * c[LMUY]
    dy = mu_y * fz
    if c[LOAD_PROPORTIONAL] > 0.5:
        kya = c[PKY1] * fz * c[LKYA]
    else:
        kya = (c[PKY1] * c[FNOMIN] * math.sin(2.0 * math.atan(fz / (c[PKY2] * c[FNOMIN])))
               * c[LKYA])
    by = kya / (cy * dy + 1e-12 * (1.0 if dy >= 0 else -1.0))
    sh = c[PHY1] + c[PHY2] * dfz
    sv = fz * (c[PVY1] + c[PVY2] * dfz) * c[LMUY]
    e0 = c[PEY1] + c[PEY2] * dfz
    return by, cy, dy, e0, sh, sv


@numba.njit(cache=True)
def fy_pure_t(c: np.ndarray, fz: float, alpha_t: float) -> float:
    """Pure-slip lateral force [N] for the TYDEX slip angle ``alpha_t`` [rad]."""
    if fz <= 0.0:
        return 0.0
    dfz = _dfz(c, fz)
    by, cy, dy, e0, sh, sv = _lateral_coeffs(c, fz, dfz)
    x = alpha_t + sh
    sgn = 1.0 if x >= 0.0 else -1.0
    ey = e0 * (1.0 - c[PEY3] * sgn)
    if ey > 1.0:
        ey = 1.0
    bx = by * x
    return dy * math.sin(cy * math.atan(bx - ey * (bx - math.atan(bx)))) + sv


@numba.njit(cache=True)
def cornering_stiffness_scalar(c: np.ndarray, fz: float) -> float:
    """Cornering stiffness dF_y/d alpha at alpha = 0 [N/rad] (lpvlane sign: positive)."""
    if fz <= 0.0:
        return 0.0
    dfz = _dfz(c, fz)
    by, cy, dy, e0, sh, sv = _lateral_coeffs(c, fz, dfz)
    x = sh
    sgn = 1.0 if x >= 0.0 else -1.0
    ey = e0 * (1.0 - c[PEY3] * sgn)
    if ey > 1.0:
        ey = 1.0
    bx = by * x
    u = bx - ey * (bx - math.atan(bx))
    du = by - ey * (by - by / (1.0 + bx * bx))
    dfdx = dy * math.cos(cy * math.atan(u)) * cy / (1.0 + u * u) * du
    return -dfdx  # d/d alpha = -d/d alpha_t


@numba.njit(cache=True)
def fx_pure(c: np.ndarray, fz: float, kappa: float) -> float:
    """Pure-slip longitudinal force [N] for the slip ratio ``kappa`` [-]."""
    if fz <= 0.0:
        return 0.0
    dfz = _dfz(c, fz)
    cx = c[PCX1]
    dx = (c[PDX1] + c[PDX2] * dfz) * fz
    kx = fz * (c[PKX1] + c[PKX2] * dfz) * math.exp(c[PKX3] * dfz)
    bx = kx / (cx * dx + 1e-12)
    x = kappa + c[PHX1] + c[PHX2] * dfz
    sgn = 1.0 if x >= 0.0 else -1.0
    ex = (c[PEX1] + c[PEX2] * dfz + c[PEX3] * dfz * dfz) * (1.0 - c[PEX4] * sgn)
    if ex > 1.0:
        ex = 1.0
    b = bx * x
    sv = fz * (c[PVX1] + c[PVX2] * dfz)
    return dx * math.sin(cx * math.atan(b - ex * (b - math.atan(b)))) + sv


@numba.njit(cache=True)
def _weight(b: float, cc: float, e: float, x: float, sh: float) -> float:
    """Cosine weighting function G of MF 5.2 combined slip, normalised to 1 at x = 0."""
    xs = x + sh
    num = math.cos(cc * math.atan(b * xs - e * (b * xs - math.atan(b * xs))))
    den = math.cos(cc * math.atan(b * sh - e * (b * sh - math.atan(b * sh))))
    return num / den


@numba.njit(cache=True)
def forces_combined(c: np.ndarray, fz: float, alpha: float, kappa: float) -> tuple[float, float]:
    """Combined-slip forces (F_x, F_y) [N] in the wheel frame for lpvlane's ``alpha`` [rad]."""
    if fz <= 0.0:
        return 0.0, 0.0
    alpha_t = -alpha
    dfz = _dfz(c, fz)
    fx0 = fx_pure(c, fz, kappa)
    fy0 = fy_pure_t(c, fz, alpha_t)
    bxa = c[RBX1] * math.cos(math.atan(c[RBX2] * kappa))
    gxa = _weight(bxa, c[RCX1], c[REX1] + c[REX2] * dfz, alpha_t, c[RHX1])
    byk = c[RBY1] * math.cos(math.atan(c[RBY2] * (alpha_t - c[RBY3])))
    gyk = _weight(byk, c[RCY1], c[REY1] + c[REY2] * dfz, kappa, c[RHY1] + c[RHY2] * dfz)
    mu_y = (c[PDY1] + c[PDY2] * dfz) * c[LMUY]
    dvyk = mu_y * fz * (c[RVY1] + c[RVY2] * dfz) * math.cos(math.atan(c[RVY4] * alpha_t))
    svyk = dvyk * math.sin(c[RVY5] * math.atan(c[RVY6] * kappa))
    return gxa * fx0, gyk * fy0 + svyk


@numba.njit(cache=True)
def forces_combined_side(c: np.ndarray, fz: float, alpha: float, kappa: float,
                         side: float) -> tuple[float, float]:
    """As :func:`forces_combined` for a tyre mounted on ``side`` (+1 left, -1 right).

    A right-hand tyre is the mirror image of the measured (left-hand) one, so the offsets from
    conicity and ply steer (PHY*, PVY*, RHY*, RVY*) cancel on an axle instead of pulling the car.
    """
    if side >= 0.0:
        return forces_combined(c, fz, alpha, kappa)
    fx, fy = forces_combined(c, fz, -alpha, kappa)
    return fx, -fy


# ---------------------------------------------------------------------------------------------
# Convenience wrappers on arrays (Python level).
# ---------------------------------------------------------------------------------------------
def _combined_forces(tyre: TyreParams, fz_n, alpha_rad, kappa) -> np.ndarray:
    """(..., 2) array of (F_x, F_y) [N] over broadcastable inputs (combined slip)."""
    c = tyre.as_array()
    fz, a, k = np.broadcast_arrays(np.asarray(fz_n, float), np.asarray(alpha_rad, float),
                                   np.asarray(kappa, float))
    out = np.empty(fz.shape + (2,))
    for idx in np.ndindex(fz.shape):
        out[idx] = forces_combined(c, fz[idx], a[idx], k[idx])
    return out


def lateral_force(tyre: TyreParams, fz_n: np.ndarray | float, alpha_rad: np.ndarray | float,
                  kappa: np.ndarray | float = 0.0) -> np.ndarray:
    """Lateral force [N] (combined slip), vectorised over broadcastable inputs."""
    return _combined_forces(tyre, fz_n, alpha_rad, kappa)[..., 1]


def longitudinal_force(tyre: TyreParams, fz_n: np.ndarray | float, kappa: np.ndarray | float,
                       alpha_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """Longitudinal force [N] (combined slip), vectorised over broadcastable inputs."""
    return _combined_forces(tyre, fz_n, alpha_rad, kappa)[..., 0]


def cornering_stiffness(tyre: TyreParams, fz_n: np.ndarray | float) -> np.ndarray:
    """Cornering stiffness K_y(F_z) = dF_y/d alpha at alpha = 0 of ONE tyre [N/rad]."""
    c = tyre.as_array()
    fz = np.asarray(fz_n, float)
    out = np.empty(fz.shape)
    for idx in np.ndindex(fz.shape):
        out[idx] = cornering_stiffness_scalar(c, fz[idx])
    return out if out.ndim else out[()]


def axle_cornering_stiffness(tyre: TyreParams, fz_left_n: float, fz_right_n: float) -> float:
    """Axle cornering stiffness (the paper's 2C) [N/rad] for the two wheel loads of one axle."""
    c = tyre.as_array()
    return cornering_stiffness_scalar(c, fz_left_n) + cornering_stiffness_scalar(c, fz_right_n)


# ---------------------------------------------------------------------------------------------
# Four-tyre kernel for the plant: branch-free, structure-of-arrays, so that LLVM vectorises the
# loop over the wheels. atan/sin/cos are polynomial (Cephes) kernels written out here, because
# this numba/llvmlite has no vector math library (no SVML): a libm call inside the loop would
# keep it scalar. They agree with libm to a few ulp, and the forces with :func:`forces_combined`
# to ~1e-15 relative, ~1e-11 at worst on forces near zero (tests/vehicle/test_tyre_fast.py
# checks 1e-9).
# ---------------------------------------------------------------------------------------------
_FAST = {"nnan", "ninf", "nsz", "arcp", "contract"}  # no reassociation: keeps Cody-Waite exact
_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17
_PIO2_1 = 1.57079632673412561417e+00   # first 33 bits of pi/2
_PIO2_1T = 6.07710050650619224932e-11  # pi/2 - _PIO2_1
_TWO_OVER_PI = 0.636619772367581343076


@numba.njit(cache=True, inline="always", fastmath=_FAST, error_model="numpy")
def _atan_fast(x: float) -> float:
    """Cephes ``atan`` without branches (selects only)."""
    t = abs(x)
    big = t > _T3P8
    mid = t > 0.66
    # one two-way select per step (nested ternaries would become branches)
    num = t - 1.0 if mid else t
    num = -1.0 if big else num
    den = t + 1.0 if mid else 1.0
    den = t if big else den
    y0 = 0.25 * math.pi if mid else 0.0
    y0 = 0.5 * math.pi if big else y0
    mb = 0.5 * _MOREBITS if mid else 0.0
    mb = _MOREBITS if big else mb
    w = num / den
    z = w * w
    p = ((((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z
           - 7.500855792314704667340e1) * z - 1.228866684490136173410e2) * z
         - 6.485021904942025371773e1)
    q = (((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z
           + 4.328810604912902668951e2) * z + 4.853903996359136964868e2) * z
         + 1.945506571482613964425e2)
    r = y0 + ((w * (z * p / q) + w) + mb)
    return math.copysign(r, x)


@numba.njit(cache=True, inline="always", fastmath=_FAST, error_model="numpy")
def _sincos_reduced(x: float, shift: float) -> float:
    """sin(x + shift * pi/2) for a small integer ``shift`` (0: sin, 1: cos), Cephes kernels."""
    q = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - q * _PIO2_1) - q * _PIO2_1T
    z = r * r
    s = r + r * z * (((((1.58962301576546568060e-10 * z - 2.50507477628578072866e-8) * z
                        + 2.75573136213857245213e-6) * z - 1.98412698295895385996e-4) * z
                      + 8.33333333332211858878e-3) * z - 1.66666666666666307295e-1)
    co = 1.0 - 0.5 * z + z * z * (((((-1.13585365213876817300e-11 * z
                                      + 2.08757008419747316778e-9) * z
                                     - 2.75573141792967388112e-7) * z
                                    + 2.48015872888517045348e-5) * z
                                   - 1.38888888888730564116e-3) * z
                                  + 4.16666666666665929218e-2)
    n = q + shift
    n = n - 4.0 * math.floor(0.25 * n)  # quadrant 0..3
    v = co if abs(n - 2.0) == 1.0 else s  # odd quadrant
    return -v if n >= 2.0 else v


@numba.njit(cache=True, inline="always", fastmath=_FAST, error_model="numpy")
def _sin_fast(x: float) -> float:
    return _sincos_reduced(x, 0.0)


@numba.njit(cache=True, inline="always", fastmath=_FAST, error_model="numpy")
def _cos_fast(x: float) -> float:
    return _sincos_reduced(x, 1.0)


@numba.njit(cache=True, inline="always", fastmath=_FAST, error_model="numpy")
def _mf_curve_arg(b: float, e: float, x: float) -> float:
    """atan(B x - E (B x - atan(B x))): the Magic Formula's inner angle."""
    bx = b * x
    return _atan_fast(bx - e * (bx - _atan_fast(bx)))


@numba.njit(cache=True, fastmath=_FAST, error_model="numpy")
def forces_combined4(c: np.ndarray, fz: np.ndarray, alpha: np.ndarray, kappa: np.ndarray,
                     fx: np.ndarray, fy: np.ndarray) -> None:
    """:func:`forces_combined_side` for the four wheels FL, FR, RL, RR at once.

    Sides alternate (+1, -1, +1, -1), as in the plant's wheel order. Inputs and outputs are
    arrays of length 4 (outputs may not alias inputs). Results equal the scalar reference to
    rounding (~1e-15 relative, ~1e-11 on forces near zero); non-finite inputs are not
    supported (the plant checks its state outside this kernel).
    """
    fnom = c[FNOMIN]
    prop = c[LOAD_PROPORTIONAL] > 0.5
    pcx1 = c[PCX1]
    pdx1, pdx2 = c[PDX1], c[PDX2]
    pex1, pex2, pex3, pex4 = c[PEX1], c[PEX2], c[PEX3], c[PEX4]
    pkx1, pkx2, pkx3 = c[PKX1], c[PKX2], c[PKX3]
    phx1, phx2, pvx1, pvx2 = c[PHX1], c[PHX2], c[PVX1], c[PVX2]
    pcy1, pdy1, pdy2 = c[PCY1], c[PDY1], c[PDY2]
    pey1, pey2, pey3 = c[PEY1], c[PEY2], c[PEY3]
    pky1, pky2 = c[PKY1], c[PKY2]
    lmuy, lkya = c[LMUY], c[LKYA]
    phy1, phy2, pvy1, pvy2 = c[PHY1], c[PHY2], c[PVY1], c[PVY2]
    rbx1, rbx2, rcx1, rex1, rex2, rhx1 = c[RBX1], c[RBX2], c[RCX1], c[REX1], c[REX2], c[RHX1]
    rby1, rby2, rby3, rcy1 = c[RBY1], c[RBY2], c[RBY3], c[RCY1]
    rey1, rey2, rhy1, rhy2 = c[REY1], c[REY2], c[RHY1], c[RHY2]
    rvy1, rvy2, rvy4, rvy5, rvy6 = c[RVY1], c[RVY2], c[RVY4], c[RVY5], c[RVY6]
    # exp(PKX3 dfz) is the one transcendental that depends on F_z alone: scalar, before the
    # vector loop (exactly 1 when there is no load dependency); fx holds it until overwritten.
    for i in range(4):
        fx[i] = 1.0
    if not prop and pkx3 != 0.0:
        for i in range(4):
            fx[i] = math.exp(pkx3 * (fz[i] - fnom) / fnom)
    n = fz.shape[0]
    # a run-time trip count: with a constant 4 LLVM unrolls the loop and does not vectorise it
    for i in range(n):
        side = 1.0 - 2.0 * (i & 1)
        fz_in = fz[i]
        loaded = fz_in > 0.0
        f = fz_in if loaded else fnom  # any positive value: the lane is zeroed below
        alpha_t = -side * alpha[i]
        k = kappa[i]
        dfz = 0.0 if prop else (f - fnom) / fnom
        # --- pure longitudinal
        dxx = (pdx1 + pdx2 * dfz) * f
        kx = f * (pkx1 + pkx2 * dfz) * fx[i]
        bx = kx / (pcx1 * dxx + 1e-12)
        xk = k + phx1 + phx2 * dfz
        sgn = 1.0 if xk >= 0.0 else -1.0
        ex = (pex1 + pex2 * dfz + pex3 * dfz * dfz) * (1.0 - pex4 * sgn)
        ex = 1.0 if ex > 1.0 else ex
        fx0 = dxx * _sin_fast(pcx1 * _mf_curve_arg(bx, ex, xk)) + f * (pvx1 + pvx2 * dfz)
        # --- pure lateral (TYDEX slip angle)
        mu_y = (pdy1 + pdy2 * dfz) * lmuy
        dy = mu_y * f
        zk = f / (pky2 * fnom)
        # sin(2 atan z) = 2 z / (1 + z^2)
        kya = lkya * (pky1 * f if prop else pky1 * fnom * (2.0 * zk / (1.0 + zk * zk)))
        by = kya / (pcy1 * dy + (1e-12 if dy >= 0.0 else -1e-12))
        xa = alpha_t + phy1 + phy2 * dfz
        sgn = 1.0 if xa >= 0.0 else -1.0
        ey = (pey1 + pey2 * dfz) * (1.0 - pey3 * sgn)
        ey = 1.0 if ey > 1.0 else ey
        fy0 = dy * _sin_fast(pcy1 * _mf_curve_arg(by, ey, xa)) + f * (pvy1 + pvy2 * dfz) * lmuy
        # --- combined-slip weights; cos(atan u) = 1 / sqrt(1 + u^2)
        u = rbx2 * k
        bxa = rbx1 / math.sqrt(1.0 + u * u)
        exa = rex1 + rex2 * dfz
        gxa = _cos_fast(rcx1 * _mf_curve_arg(bxa, exa, alpha_t + rhx1))
        gxa = gxa / _cos_fast(rcx1 * _mf_curve_arg(bxa, exa, rhx1))
        u = rby2 * (alpha_t - rby3)
        byk = rby1 / math.sqrt(1.0 + u * u)
        eyk = rey1 + rey2 * dfz
        shyk = rhy1 + rhy2 * dfz
        gyk = _cos_fast(rcy1 * _mf_curve_arg(byk, eyk, k + shyk))
        gyk = gyk / _cos_fast(rcy1 * _mf_curve_arg(byk, eyk, shyk))
        u = rvy4 * alpha_t
        dvyk = mu_y * f * (rvy1 + rvy2 * dfz) / math.sqrt(1.0 + u * u)
        svyk = dvyk * _sin_fast(rvy5 * _atan_fast(rvy6 * k))
        fx[i] = gxa * fx0 if loaded else 0.0
        fy[i] = side * (gyk * fy0 + svyk) if loaded else 0.0
