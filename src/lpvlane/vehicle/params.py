"""Vehicle parameter sets: typed, frozen, validated, with SI units in every field name.

Presets live as TOML files in ``lpvlane/data/vehicles``; a user file goes through the same
validated path (:func:`load_vehicle`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from lpvlane.conventions import GRAVITY_MPS2
from lpvlane.errors import ConfigError, ParameterError
from lpvlane.validation import check_positive, check_range, from_mapping, read_toml


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body, suspension, wheel and steering data of one vehicle.

    Attributes
    ----------
    name : str
        Identifier of the parameter set.
    mass_kg : float
        Total vehicle mass m [kg].
    yaw_inertia_kgm2 : float
        Yaw moment of inertia I_z about the CG [kg m^2].
    lf_m, lr_m : float
        Distances from the CG to the front and rear axle [m].
    track_front_m, track_rear_m : float
        Track widths [m].
    cg_height_m : float
        CG height of the total mass above ground [m].
    sprung_mass_kg : float
        Sprung mass m_s [kg] (less than ``mass_kg``; the rest is split over the axles).
    sprung_cg_height_m : float
        Height of the sprung-mass CG above ground [m].
    roll_center_height_m : float
        Height of the roll axis above ground [m] (same front and rear).
    roll_stiffness_front_nmprad, roll_stiffness_rear_nmprad : float
        Roll stiffness of each axle [N m/rad]; their sum is K_roll.
    roll_damping_nmsprad : float
        Roll damping C_roll [N m s/rad].
    roll_inertia_kgm2 : float
        Roll inertia of the sprung mass about its own CG [kg m^2].
    wheel_radius_m, wheel_inertia_kgm2 : float
        Effective rolling radius [m] and spin inertia of one wheel [kg m^2].
    steer_max_rad, steer_rate_max_radps : float
        Road-wheel steering angle and rate limits [rad], [rad/s].
    steer_time_constant_s : float
        Time constant of the first-order steering actuator [s].
    brake_front_share, drive_front_share : float
        Fraction of brake / drive torque on the front axle [-].
    drag_area_m2 : float
        Aerodynamic drag area C_d A [m^2].
    rolling_resistance_coeff : float
        Rolling-resistance coefficient f_r [-].
    reference_point_x_m : float
        Body reference point forward of the CG [m], [-3, 3]: where the camera's look-ahead
        and the IMU are referenced and the lane errors are measured. 0 for a vehicle as
        specified (the reference point is its CG); :func:`with_payload` keeps it at the
        unloaded CG, since a payload moves the mass centre, not the sensors.
    lookahead_m : float
        Look-ahead distance L of the lane-keeping error model [m].
    width_m : float
        Overall vehicle width [m] (decides when a wheel crosses the lane marking).
    tyre : str
        Name of the tyre coefficient set (``lpvlane/data/tyres``).
    description : str
        Free text, including sources.
    """

    name: str
    mass_kg: float
    yaw_inertia_kgm2: float
    lf_m: float
    lr_m: float
    track_front_m: float
    track_rear_m: float
    cg_height_m: float
    sprung_mass_kg: float
    sprung_cg_height_m: float
    roll_center_height_m: float
    roll_stiffness_front_nmprad: float
    roll_stiffness_rear_nmprad: float
    roll_damping_nmsprad: float
    roll_inertia_kgm2: float
    wheel_radius_m: float
    wheel_inertia_kgm2: float
    steer_max_rad: float
    steer_rate_max_radps: float
    steer_time_constant_s: float = 0.05
    brake_front_share: float = 0.6
    drive_front_share: float = 0.0
    drag_area_m2: float = 0.62
    rolling_resistance_coeff: float = 0.012
    lookahead_m: float = 10.0
    width_m: float = 1.8
    reference_point_x_m: float = 0.0
    tyre: str = "pac2002_205_60r15"
    description: str = ""

    def __post_init__(self) -> None:
        ctx = f"vehicle '{self.name}'"
        for name in (
            "mass_kg", "yaw_inertia_kgm2", "lf_m", "lr_m", "track_front_m", "track_rear_m",
            "cg_height_m", "sprung_mass_kg", "sprung_cg_height_m", "roll_stiffness_front_nmprad",
            "roll_stiffness_rear_nmprad", "roll_inertia_kgm2", "wheel_radius_m",
            "wheel_inertia_kgm2", "steer_max_rad", "steer_rate_max_radps",
            "steer_time_constant_s",
        ):
            check_positive(name, getattr(self, name), context=ctx)
        check_range("mass_kg", self.mass_kg, 100.0, 50000.0, context=ctx)
        check_range("sprung_mass_kg", self.sprung_mass_kg, 0.0, self.mass_kg,
                    low_open=True, context=ctx)
        check_range("roll_center_height_m", self.roll_center_height_m, -0.5,
                    self.sprung_cg_height_m, high_open=True, context=ctx)
        check_range("roll_damping_nmsprad", self.roll_damping_nmsprad, 0.0, context=ctx)
        check_range("steer_max_rad", self.steer_max_rad, 0.0, 1.5, low_open=True, context=ctx)
        for name in ("brake_front_share", "drive_front_share"):
            check_range(name, getattr(self, name), 0.0, 1.0, context=ctx)
        check_range("drag_area_m2", self.drag_area_m2, 0.0, 20.0, context=ctx)
        check_range("rolling_resistance_coeff", self.rolling_resistance_coeff, 0.0, 0.1,
                    context=ctx)
        check_range("lookahead_m", self.lookahead_m, 0.0, 60.0, context=ctx)
        check_range("width_m", self.width_m, 0.5, 3.0, context=ctx)
        check_range("reference_point_x_m", self.reference_point_x_m, -3.0, 3.0, context=ctx)
        if self.roll_stiffness_nmprad <= self.sprung_mass_kg * GRAVITY_MPS2 * self.h_rc_m:
            raise ParameterError(
                "roll_stiffness_front_nmprad + roll_stiffness_rear_nmprad",
                self.roll_stiffness_nmprad,
                f"> m_s g h_rc = {self.sprung_mass_kg * GRAVITY_MPS2 * self.h_rc_m:.1f} N m/rad "
                "(otherwise the body has no static roll equilibrium and no roll speed bound)",
                ctx,
            )

    # Derived quantities (never stored, so they cannot disagree with the fields).
    @property
    def wheelbase_m(self) -> float:
        """Wheelbase l_f + l_r [m]."""
        return self.lf_m + self.lr_m

    @property
    def roll_stiffness_nmprad(self) -> float:
        """Total roll stiffness K_roll [N m/rad]."""
        return self.roll_stiffness_front_nmprad + self.roll_stiffness_rear_nmprad

    @property
    def h_rc_m(self) -> float:
        """The paper's h_rc: height of the sprung-mass CG above the roll axis [m]."""
        return self.sprung_cg_height_m - self.roll_center_height_m

    @property
    def roll_inertia_axis_kgm2(self) -> float:
        """Sprung-mass roll inertia about the roll axis, I_x + m_s h_rc^2 [kg m^2]."""
        return self.roll_inertia_kgm2 + self.sprung_mass_kg * self.h_rc_m**2

    @property
    def static_axle_loads_n(self) -> tuple[float, float]:
        """Static vertical load on the front and rear axle [N]."""
        w = self.mass_kg * GRAVITY_MPS2
        return w * self.lr_m / self.wheelbase_m, w * self.lf_m / self.wheelbase_m

    def replace(self, **changes: object) -> "VehicleParams":
        """Return a validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


def _data_dir(kind: str) -> Path:
    return Path(str(resources.files("lpvlane") / "data" / kind))


def preset_names(kind: str = "vehicles") -> list[str]:
    """Names of the shipped presets of ``kind`` ('vehicles' or 'tyres')."""
    return sorted(p.stem for p in _data_dir(kind).glob("*.toml"))


def resolve_preset(name_or_path: str | Path, kind: str) -> Path:
    """Map a preset name or a file path to a TOML path, with a clear error listing presets."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    candidate = _data_dir(kind) / f"{name_or_path}.toml"
    if not candidate.exists():
        raise ConfigError(
            f"unknown {kind[:-1]} preset {str(name_or_path)!r}; shipped presets: "
            f"{preset_names(kind)} (or give a path to a .toml file)"
        )
    return candidate


def load_vehicle(name_or_path: str | Path = "bmw_320i", **overrides: object) -> VehicleParams:
    """Load a vehicle preset by name, or a user TOML file, through one validated path.

    Parameters
    ----------
    name_or_path : str or Path
        A preset name (see :func:`preset_names`) or a path to a TOML file with the fields of
        :class:`VehicleParams`.
    **overrides
        Fields to replace after loading (validated as well).
    """
    path = resolve_preset(name_or_path, "vehicles")
    data = read_toml(path)
    data.update(overrides)
    return from_mapping(VehicleParams, data, context=str(path))


def with_payload(veh: VehicleParams, payload_kg: float = 0.0, payload_x_m: float = 0.0,
                 payload_z_m: float = 0.0, cg_height_scale: float = 1.0) -> VehicleParams:
    """A loaded and/or raised variant of ``veh`` with mass, CG and inertias kept consistent.

    First every height of the sprung body (``cg_height_m``, ``sprung_cg_height_m``) is
    multiplied by ``cg_height_scale`` (the roll axis stays where the suspension puts it); then a
    point mass ``payload_kg`` is added to the sprung body, ``payload_x_m`` forward of the
    (original) CG and ``payload_z_m`` above it, on the centre line:

    * ``mass_kg`` and ``sprung_mass_kg`` grow by ``payload_kg``;
    * the CG moves forward by ``dx = m_p x_p / m'`` (``lf_m -= dx``, ``lr_m += dx``) and up by
      ``m_p z_p / m'``; the sprung CG height is the mass-weighted mean of body and payload;
    * ``yaw_inertia_kgm2`` (about the new CG, parallel-axis theorem):
      ``I_z + m dx^2 + m_p (x_p - dx)^2``;
    * ``roll_inertia_kgm2`` (sprung mass about its own new CG):
      ``I_x + m_s dz_s^2 + m_p (z_p,abs - h_s')^2``;
    * ``reference_point_x_m`` decreases by ``dx``: the body reference point (camera, IMU,
      lane errors) stays where it was on the body, now ``-dx`` ahead of the new CG.

    The payload's own inertia about its centre is neglected (a point mass). The result is
    validated (e.g. the roll axis must stay below the sprung CG). Parameters in SI units; the
    name records the change, e.g. ``bmw_320i+250kg@-0.5,0`` or ``bmw_320i*h1.3``.
    """
    ctx = f"vehicle variant of '{veh.name}'"
    mp = check_range("payload_kg", payload_kg, 0.0, 5000.0, context=ctx)
    xp = check_range("payload_x_m", payload_x_m, -3.0, 3.0, context=ctx)
    zp = check_range("payload_z_m", payload_z_m, -veh.cg_height_m, 2.0, context=ctx)
    sc = check_range("cg_height_scale", cg_height_scale, 0.5, 2.0, context=ctx)
    name = veh.name
    h, hs = veh.cg_height_m * sc, veh.sprung_cg_height_m * sc
    if sc != 1.0:
        name += f"*h{sc:g}"
    m, ms = veh.mass_kg, veh.sprung_mass_kg
    lf, lr, iz, ix = veh.lf_m, veh.lr_m, veh.yaw_inertia_kgm2, veh.roll_inertia_kgm2
    if mp > 0.0:
        m2, ms2 = m + mp, ms + mp
        dx = mp * xp / m2
        zabs = h + zp  # payload height above ground
        h2 = (m * h + mp * zabs) / m2
        hs2 = (ms * hs + mp * zabs) / ms2
        iz = iz + m * dx**2 + mp * (xp - dx) ** 2
        ix = ix + ms * (hs2 - hs) ** 2 + mp * (zabs - hs2) ** 2
        lf, lr, m, ms, h, hs = lf - dx, lr + dx, m2, ms2, h2, hs2
        name += f"+{mp:g}kg@{xp:g},{zp:g}"
    if name == veh.name:
        return veh
    return veh.replace(name=name, mass_kg=m, sprung_mass_kg=ms, lf_m=lf, lr_m=lr,
                       cg_height_m=h, sprung_cg_height_m=hs, yaw_inertia_kgm2=iz,
                       roll_inertia_kgm2=ix,
                       # the sensors stay on the body: the CG moved dx = lf - lf' forward
                       reference_point_x_m=veh.reference_point_x_m - (veh.lf_m - lf))


def vehicle(name_or_path: str | Path = "bmw_320i", **overrides: object) -> VehicleParams:
    """Small factory alias of :func:`load_vehicle` (python-control style)."""
    return load_vehicle(name_or_path, **overrides)
