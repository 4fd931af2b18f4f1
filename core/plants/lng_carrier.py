"""The default plant: a 3-DOF MMG-type model of the 1:24 twin-azipod LNG carrier.

A documented stand-in for the private 'Dorchester Lady' model (SPEC section 3): surge, sway
and yaw of the hull (Yasukawa & Yoshimura 2015 MMG form), two coupled azipods aft that
vector their thrust, a lift term for the pod housings, and the actuator dynamics. Every
value lives in :class:`LngCarrierParameters`, which names its source or marks it an
estimate; :func:`lim.core.plants.lng_dynamics.lng_rhs` is the right-hand side, written once in
scalar-friendly numpy so that the batch path (numpy arrays) and the compiled kernel
(:mod:`lim.core.plants._lng_kernel`) evaluate the very same expressions.

Conventions: body axes at midship, x forward, y to starboard; earth frame x north, y east,
heading psi from north towards east. A positive pod angle ``delta`` turns the ship to
starboard (positive yaw rate), as a positive rudder angle in MMG: the pods point their
thrust (and their housings' lift) to port at the stern.

The set point ``n`` is read as the propeller rate in rev/s (the paper's set points 6..8
give propeller advance ratios J of 0.4-0.5, where the KVLCC2 open-water curve holds).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources

import numpy as np
from scipy.optimize import brentq

from lim.core.base.environment import WindModel
from lim.core.base.errors import BadInput
from lim.core.plant import OperatingPoint, Plant, Variable
from lim.core.plant.info import ChannelInfo, CombinedInfo
from lim.core.plants.lng_dynamics import P_NAMES, force_rates, lng_rhs
from lim.core.plants.lng_reference_lim import reference_lim
from lim.core.plants.lng_table1 import (
    DEFAULT_DURATION_S,
    LONG_PERIOD_S,
    TABLE1_PERIOD_S,
    TABLE1_STD,
)


def _p(value: float | None, unit: str, source: str):
    """A parameter field with its unit and source (or 'estimate')."""
    return field(default=value, metadata={"unit": unit, "source": source})


@dataclass(frozen=True)
class LngCarrierParameters:
    """Every number of the default plant, with its unit and where it comes from.

    Nondimensional hull coefficients (primed) follow Yasukawa & Yoshimura (2015): forces
    over ``0.5 rho L d U^2``, moments over ``0.5 rho L^2 d U^2``, ``v' = v/U``,
    ``r' = r L/U``. "calibrated" values were tuned so that the plant meets the calibration
    targets of SPEC section 3 (tests/test_plant_calibration.py).
    """
    # --- hull particulars -------------------------------------------------------------------
    rho: float = _p(1000.0, "kg/m^3", "fresh water (the model sails on Lake Silm, Ilawa)")
    length_m: float = _p(11.55, "m", "Ilawa model particulars")
    beam_m: float = _p(1.80, "m", "Ilawa model particulars")
    draught_m: float = _p(0.48, "m", "estimate")
    block_coefficient: float = _p(0.75, "-", "estimate")
    yaw_gyration_ratio: float = _p(0.25, "-", "estimate (k_zz / L)")
    # --- added masses -------------------------------------------------------------------------
    surge_added_mass_coeff: float = _p(2.7, "-", "MSS: m_x = 2.7 rho V^(5/3) / L^2 (Fossen)")
    sway_added_mass_nd: float = _p(0.223, "-", "KVLCC2 m_y' (Yasukawa & Yoshimura 2015)")
    yaw_added_inertia_nd: float = _p(0.011, "-", "KVLCC2 J_z' (Yasukawa & Yoshimura 2015)")
    # --- hull forces: surge -------------------------------------------------------------------
    R0: float = _p(0.022, "-", "KVLCC2 R_0' (Yasukawa & Yoshimura 2015)")
    X_vv: float = _p(-0.040, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    X_vr: float = _p(0.002, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    X_rr: float = _p(0.011, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    X_vvvv: float = _p(0.771, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    # --- hull forces: sway and yaw; linear terms from Kijima (1990) formulas ------------------
    # Kijima: Y_v' = -(pi k/2 + 1.4 Cb B/L), Y_r' = m_x' + pi k/4, N_v' = -k,
    # N_r' = -0.54 k + k^2 with k = 2d/L; None = computed from the particulars.
    Y_v: float | None = _p(None, "-", "Kijima (1990) formula")
    Y_r: float | None = _p(None, "-", "Kijima (1990) formula")
    N_v: float | None = _p(None, "-", "Kijima (1990) formula")
    N_r: float | None = _p(None, "-", "Kijima (1990) formula")
    Y_vvv: float = _p(-1.607, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    Y_vvr: float = _p(0.379, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    Y_vrr: float = _p(-0.391, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    Y_rrr: float = _p(0.008, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    N_vvv: float = _p(-0.030, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    N_vvr: float = _p(-0.294, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    N_vrr: float = _p(0.055, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    N_rrr: float = _p(-0.013, "-", "KVLCC2 (Yasukawa & Yoshimura 2015)")
    yaw_damping_factor: float = _p(4.0, "-", "calibrated: scales N_r' (yaw-rate settling)")
    # --- azipods ----------------------------------------------------------------------------
    pod_diameter_m: float = _p(0.284, "m", "calibrated: n = 7 gives u = 1.10 m/s")
    kt0: float = _p(0.2931, "-", "KVLCC2 propeller K_T(J) (Yasukawa & Yoshimura 2015)")
    kt1: float = _p(-0.2753, "-", "KVLCC2 propeller K_T(J) (Yasukawa & Yoshimura 2015)")
    kt2: float = _p(-0.1359, "-", "KVLCC2 propeller K_T(J) (Yasukawa & Yoshimura 2015)")
    wake_fraction: float = _p(0.2, "-", "estimate")
    thrust_deduction: float = _p(0.2, "-", "estimate")
    pod_x_ratio: float = _p(-0.47, "-", "estimate (pod position x_P / L, aft of midship)")
    pod_y_m: float = _p(0.35, "m", "estimate (lateral offset of each pod, +-)")
    # --- pod housing lift (MMG rudder-like, in the slipstream) ------------------------------
    housing_lift_area_m2: float = _p(0.20, "m^2", "calibrated: lift slope x area of both housings")
    housing_flow_straightening: float = _p(0.5, "-", "calibrated (MMG gamma_R-like)")
    slipstream_factor: float = _p(0.5, "-", "estimate (MMG kappa: share of the jet reached)")
    # --- actuators --------------------------------------------------------------------------
    n_time_constant_s: float = _p(3.0, "s", "estimate (SPEC 3: about 3 s)")
    n_dead_time_s: float = _p(0.0, "s", "estimate (optional dead time, off)")
    delta_time_constant_s: float = _p(0.5, "s", "estimate (servo loop)")
    delta_rate_deg_s: float = _p(15.0, "deg/s", "estimate (SPEC 3: about 15 deg/s)")
    delta_limit_deg: float = _p(35.0, "deg", "SPEC 3")
    n_min: float = _p(0.0, "rev/s", "estimate (ahead only)")
    n_max: float = _p(10.0, "rev/s", "estimate (n0 + 3 std of the paper's largest std 1)")
    # --- operating point --------------------------------------------------------------------
    n0: float = _p(7.0, "rev/s", "paper: half ahead")
    delta0_deg: float = _p(0.0, "deg", "paper")
    # --- valid envelope (outside it the trial is marked failed) -----------------------------
    u_min_mps: float = _p(0.05, "m/s", "MMG hull model valid ahead only")
    u_max_mps: float = _p(3.0, "m/s", "estimate")
    v_max_mps: float = _p(1.0, "m/s", "estimate (drift angle within the KVLCC2 data)")
    r_max_rad_s: float = _p(0.2, "rad/s", "estimate (r' = r L/U within the KVLCC2 data)")
    # --- optional environment (off by default) ----------------------------------------------
    current_speed_mps: float = _p(0.0, "m/s", "environment: uniform current, off")
    current_direction_deg: float = _p(0.0, "deg", "environment: current going towards")
    noise_dx_m: float = _p(0.0, "m", "environment: measurement noise std on dx, off")
    noise_dy_m: float = _p(0.0, "m", "environment: measurement noise std on dy, off")
    noise_dpsi_deg: float = _p(0.0, "deg", "environment: measurement noise std on dpsi, off")
    wind_speed_mps: float = _p(0.0, "m/s", "environment: mean true wind speed, off")
    wind_direction_deg: float = _p(0.0, "deg", "environment: where the wind comes from "
                                   "(0: from ahead on the reference track)")
    gust_std_mps: float = _p(0.0, "m/s", "environment: Gauss-Markov gust std, off")
    gust_time_constant_s: float = _p(12.0, "s", "environment: gust correlation time")
    gust_events_per_h: float = _p(0.0, "1/h", "environment: discrete 1-cos gusts per hour, "
                                  "off")
    gust_event_peak_mps: float = _p(0.6, "m/s", "environment: largest discrete gust peak")
    gust_event_length_s: float = _p(40.0, "s", "environment: typical discrete gust length")

    @property
    def wind_active(self) -> bool:
        return self.wind_speed_mps > 0 or self.gust_std_mps > 0 or self.gust_events_per_h > 0

    def to_dict(self) -> dict:
        """Values, with the Kijima coefficients resolved to numbers."""
        d = asdict(self)
        d.update(self.linear_coefficients())
        return d

    def sources(self) -> dict[str, dict[str, str]]:
        """Unit and source of each parameter."""
        return {f.name: dict(f.metadata) for f in fields(self)}

    # derived quantities -------------------------------------------------------------------
    @property
    def displacement_m3(self) -> float:
        return self.length_m * self.beam_m * self.draught_m * self.block_coefficient

    @property
    def mass_kg(self) -> float:
        return self.rho * self.displacement_m3

    def linear_coefficients(self) -> dict[str, float]:
        """Y_v', Y_r', N_v', N_r' (Kijima 1990 unless given), N_r' times the damping factor."""
        L, B, d, cb = self.length_m, self.beam_m, self.draught_m, self.block_coefficient
        k = 2 * d / L
        mx_nd = self.surge_added_mass_kg / (0.5 * self.rho * L**2 * d)
        out = {
            "Y_v": -(0.5 * math.pi * k + 1.4 * cb * B / L) if self.Y_v is None else self.Y_v,
            "Y_r": mx_nd + 0.25 * math.pi * k if self.Y_r is None else self.Y_r,
            "N_v": -k if self.N_v is None else self.N_v,
            "N_r": (-0.54 * k + k * k) if self.N_r is None else self.N_r,
        }
        out["N_r"] *= self.yaw_damping_factor
        return out

    @property
    def surge_added_mass_kg(self) -> float:
        return (self.surge_added_mass_coeff * self.rho * self.displacement_m3 ** (5 / 3)
                / self.length_m**2)

    def vector(self) -> np.ndarray:
        """The flat float vector :func:`lng_rhs` reads (layout: :data:`P_NAMES`)."""
        L, d, rho = self.length_m, self.draught_m, self.rho
        m = self.mass_kg
        lin = self.linear_coefficients()
        fs = 0.5 * rho * L * d          # force scale (times U^2)
        ms = 0.5 * rho * L**2 * d       # moment scale (times U^2)
        values = {
            "m_u": m + self.surge_added_mass_kg,
            "m_v": m + self.sway_added_mass_nd * ms,
            "i_r": m * (self.yaw_gyration_ratio * L) ** 2 + self.yaw_added_inertia_nd * ms * L**2,
            "L": L,
            "fR0": fs * self.R0, "fXvv": fs * self.X_vv, "fXvr": fs * self.X_vr * L,
            "fXrr": fs * self.X_rr * L**2, "fXvvvv": fs * self.X_vvvv,
            "fYv": fs * lin["Y_v"], "fYr": fs * lin["Y_r"] * L, "fYvvv": fs * self.Y_vvv,
            "fYvvr": fs * self.Y_vvr * L, "fYvrr": fs * self.Y_vrr * L**2,
            "fYrrr": fs * self.Y_rrr * L**3,
            "fNv": ms * lin["N_v"], "fNr": ms * lin["N_r"] * L, "fNvvv": ms * self.N_vvv,
            "fNvvr": ms * self.N_vvr * L, "fNvrr": ms * self.N_vrr * L**2,
            "fNrrr": ms * self.N_rrr * L**3,
            "D": self.pod_diameter_m,
            "kt0": rho * self.pod_diameter_m**4 * self.kt0,
            "kt1": rho * self.pod_diameter_m**3 * self.kt1,
            "kt2": rho * self.pod_diameter_m**2 * self.kt2,
            "one_w": 1 - self.wake_fraction, "one_t": 1 - self.thrust_deduction,
            "xP": self.pod_x_ratio * L, "yP": self.pod_y_m,
            "fH": 0.5 * rho * self.housing_lift_area_m2,
            "gH": self.housing_flow_straightening,
            "jet": 8.0 / (math.pi * rho * self.pod_diameter_m**2),
            "kap": self.slipstream_factor,
            "Tn": self.n_time_constant_s, "Td": self.delta_time_constant_s,
            "rate": math.radians(self.delta_rate_deg_s),
            "cx": self.current_speed_mps * math.cos(math.radians(self.current_direction_deg)),
            "cy": self.current_speed_mps * math.sin(math.radians(self.current_direction_deg)),
        }
        return np.array([values[k] for k in P_NAMES], dtype=float)


_HULL = ("R0", "X_vv", "X_vr", "X_rr", "X_vvvv", "Y_v", "Y_r", "N_v", "N_r", "Y_vvv", "Y_vvr",
         "Y_vrr", "Y_rrr", "N_vvv", "N_vvr", "N_vrr", "N_rrr")
ADMISSIBLE: dict[str, tuple[float, float, bool]] = {
    # name: (low, high, low excluded). Wide on purpose: they refuse what is not a ship (a
    # negative length, a wind of 1e308 m/s), not what is unusual (a servo of 1,000 deg/s)
    "rho": (1.0, 1e4, False), "length_m": (0.0, 1e3, True), "beam_m": (0.0, 1e3, True),
    "draught_m": (0.0, 1e3, True), "block_coefficient": (0.1, 1.0, False),
    "yaw_gyration_ratio": (0.0, 1.0, True), "surge_added_mass_coeff": (0.0, 100.0, False),
    "sway_added_mass_nd": (0.0, 100.0, False), "yaw_added_inertia_nd": (0.0, 100.0, False),
    **{name: (-100.0, 100.0, False) for name in _HULL},
    "yaw_damping_factor": (0.0, 100.0, True), "pod_diameter_m": (0.0, 100.0, True),
    "kt0": (-10.0, 10.0, False), "kt1": (-10.0, 10.0, False), "kt2": (-10.0, 10.0, False),
    "wake_fraction": (0.0, 0.95, False), "thrust_deduction": (0.0, 0.95, False),
    "pod_x_ratio": (-1.0, 1.0, False), "pod_y_m": (0.0, 100.0, False),
    "housing_lift_area_m2": (0.0, 100.0, False), "housing_flow_straightening": (0.0, 1.0, False),
    "slipstream_factor": (0.0, 1.0, False), "n_time_constant_s": (0.0, 600.0, True),
    "n_dead_time_s": (0.0, 60.0, False), "delta_time_constant_s": (0.0, 60.0, True),
    "delta_rate_deg_s": (0.0, 1e6, True), "delta_limit_deg": (0.0, 180.0, True),
    "n_min": (0.0, 100.0, False), "n_max": (0.0, 100.0, True), "n0": (0.0, 100.0, False),
    "delta0_deg": (-180.0, 180.0, False), "u_min_mps": (0.0, 100.0, True),
    "u_max_mps": (0.0, 100.0, True), "v_max_mps": (0.0, 100.0, True),
    "r_max_rad_s": (0.0, 10.0, True), "current_speed_mps": (0.0, 10.0, False),
    "current_direction_deg": (-360.0, 360.0, False), "noise_dx_m": (0.0, 10.0, False),
    "noise_dy_m": (0.0, 10.0, False), "noise_dpsi_deg": (0.0, 90.0, False),
    "wind_speed_mps": (0.0, 50.0, False), "wind_direction_deg": (-360.0, 360.0, False),
    "gust_std_mps": (0.0, 50.0, False), "gust_time_constant_s": (0.0, 3600.0, True),
    "gust_events_per_h": (0.0, 3600.0, False), "gust_event_peak_mps": (0.0, 50.0, False),
    "gust_event_length_s": (0.0, 3600.0, True),
}
"""Admissible range of each parameter of :class:`LngCarrierParameters` (its unit)."""


def _check_parameter(name: str, value: float, unit: str) -> None:
    low, high, open_low = ADMISSIBLE[name]
    if (value <= low if open_low else value < low) or value > high:
        unit_text = "" if unit == "-" else f" {unit}"
        raise BadInput(f"{name} must be in {'(' if open_low else '['}{low:g}, {high:g}]"
                       f"{unit_text}, got {value!r}", param="parameters", value=value)


WIND_PARAMETERS = ("wind_speed_mps", "wind_direction_deg", "gust_std_mps",
                   "gust_time_constant_s", "gust_events_per_h", "gust_event_peak_mps",
                   "gust_event_length_s")
"""Parameters of the optional wind (left out of the parameter hash while it is calm)."""


STATES = (
    Variable("x", "m", "north position"),
    Variable("y", "m", "east position"),
    Variable("psi", "rad", "heading"),
    Variable("u", "m/s", "surge speed"),
    Variable("v", "m/s", "sway speed (at midship)"),
    Variable("r", "rad/s", "yaw rate"),
    Variable("n_act", "rev/s", "propeller rate (after the lag)"),
    Variable("delta_act", "rad", "pod angle (after the servo)"),
)


CRITERIA_FILE = "lng_carrier_criteria.toml"
"""A. Miller's screening criteria (SPEC section 2), shipped beside this module."""

SCENARIOS = ("station_keeping", "repositioning", "approach", "speed_change", "replenishment")
"""The ship's underway-replenishment scenarios (``lng_scenarios/NAME.toml``), in run order."""


class LngCarrier(Plant):
    """The default plant: 1:24 twin-azipod LNG carrier (SPEC section 3).

    Parameters
    ----------
    params : LngCarrierParameters, optional
        Defaults to the calibrated values.
    """
    name = "lng_carrier_1to24"
    inputs = (Variable("n", "-", "azipod set point (propeller rev/s), both pods"),
              Variable("delta", "deg", "azipod angle, both pods; + turns to starboard"))
    states = STATES
    outputs = (Variable("dx", "m", "along-track deviation from the reference"),
               Variable("dy", "m", "cross-track deviation (to starboard)"),
               Variable("dpsi", "deg", "heading deviation"))
    input_bands = {"n": (6.0, 8.0)}
    """The paper: "azipod set-points should oscillate between 6 and 8" (slow to full ahead)."""
    input_rates = {"n": 0.2, "delta": 15.0}
    """n: the set point crosses the paper's 6..8 band in 10 s (its shortest change period);
    delta: the pod's slew rate (SPEC 3)."""
    description = ("3-DOF MMG-type model of the 1:24 twin-azipod LNG carrier, a stand-in for "
                   "the private 'Dorchester Lady' model (SPEC section 3)")

    def __init__(self, params: LngCarrierParameters | None = None):
        self.params = params or LngCarrierParameters()
        p = self.params
        self.p_vector = self.params.vector()
        self.input_lower = np.array([p.n_min, -p.delta_limit_deg])
        self.input_upper = np.array([p.n_max, p.delta_limit_deg])
        if not p.n_min <= p.n0 <= p.n_max:
            raise BadInput(f"n0 {p.n0!r} outside [{p.n_min}, {p.n_max}]", param="parameters",
                           value=p.n0)
        u0 = self.steady_speed(p.n0)
        self.operating_point = OperatingPoint({"n": p.n0, "delta": p.delta0_deg}, u0)

    # --- Plant interface ------------------------------------------------------------------
    def parameters(self) -> dict:
        d = self.params.to_dict()
        if not self.params.wind_active:  # calm: the hash of a calm ship stays what it was
            for k in WIND_PARAMETERS:
                d.pop(k)
        return d

    def with_parameters(self, **changes) -> LngCarrier:
        known = {f.name: f for f in fields(LngCarrierParameters)}
        for name, value in changes.items():
            if name not in known:
                raise BadInput(f"the ship has no parameter {name!r}", param="parameters",
                               value=name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise BadInput(f"{name} must be a finite number, got {value!r}",
                               param="parameters", value=value)
            _check_parameter(name, float(value), known[name].metadata["unit"])
        params = replace(self.params, **{k: float(v) for k, v in changes.items()})
        for low, high in (("n_min", "n_max"), ("u_min_mps", "u_max_mps")):
            if getattr(params, low) >= getattr(params, high):
                raise BadInput(f"{low} must be below {high}, got {getattr(params, low)!r} >= "
                               f"{getattr(params, high)!r}", param="parameters",
                               value=getattr(params, low))
        new = type(self)(params)
        new.input_bands = dict(self.input_bands)
        return new

    def with_operating_point(self, **inputs: float) -> LngCarrier:
        """Another operating point: ``n`` [rev/s] and ``delta`` [deg]; ``u0`` is the steady
        speed there. The design band must still contain it (:meth:`with_bands`)."""
        names = {"n": "n0", "delta": "delta0_deg"}
        for name, value in inputs.items():
            if name not in names:
                raise BadInput(f"the ship has no input {name!r} (inputs: n, delta)",
                               param="operating_point", value=name)
            k = self.input_index(name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                    self.input_lower[k] <= value <= self.input_upper[k]):
                raise BadInput(f"{name} = {value!r} is outside the actuator limits "
                               f"[{self.input_lower[k]:g}, {self.input_upper[k]:g}]",
                               param="operating_point", value=value)
        new = self.with_parameters(**{names[k]: v for k, v in inputs.items()})
        new.input_bands = dict(self.input_bands)
        return new.with_bands({})

    def environments(self) -> dict[str, dict]:
        """Disturbances at model scale (1:24): white position noise of 0.02 m and compass
        noise of 0.05 deg (screened through a 2-s moving average); a current of 0.01 m/s
        towards 30 deg; wind of 0.3 m/s from 60 deg with Gauss-Markov gusts (std 0.1 m/s,
        12 s) and 9 discrete 1-cos gusts an hour (peaks 0.5-1 m/s over 20-60 s); and all
        three. Under a current or wind the ship drifts sideways and turns whatever n does,
        so channel n's limits on dy and dpsi (0.1 m, 0.1 deg: n must not drive them) reject
        every trial; there they are not checked."""
        lateral_free = {"n": {"dy": {"max_abs": math.inf, "oscillates": False},
                              "dpsi": {"max_abs": math.inf, "oscillates": False}}}
        noise = {"noise_dx_m": 0.02, "noise_dy_m": 0.02, "noise_dpsi_deg": 0.05}
        current = {"current_speed_mps": 0.01, "current_direction_deg": 30.0}
        gusts = {"wind_speed_mps": 0.3, "wind_direction_deg": 60.0, "gust_std_mps": 0.1,
                 "gust_time_constant_s": 12.0, "gust_events_per_h": 9.0,
                 "gust_event_peak_mps": 1.0, "gust_event_length_s": 40.0}
        return {
            "noise": {"parameters": noise, "criteria": {"prefilter_s": 2.0},
                      "description": "measurement noise (GPS 0.02 m, compass 0.05 deg)"},
            "current": {"parameters": current, "criteria": lateral_free,
                        "description": "a current of 0.01 m/s towards 30 deg"},
            "gusts": {"parameters": gusts, "criteria": lateral_free,
                      "description": "wind 0.3 m/s from 60 deg with gusts"},
            "all": {"parameters": {**noise, **current, **gusts},
                    "criteria": {"prefilter_s": 2.0, **lateral_free},
                    "description": "noise, current and gusts together"},
        }

    def design_environment(self) -> str | None:
        """``"gusts"``: the wind's random force on the hull (Gauss-Markov and discrete gusts,
        :meth:`environments`) is the disturbance a small response drowns in. Measurement
        noise (GPS 0.02 m) is too small beside the deviations the criteria ask for (0.5 m
        and more) to tell stds apart, and a current is a steady drift, not noise; both stay
        out."""
        return "gusts"

    def wind_model(self, seed: int):
        """The wind of a trial of ``seed`` (:class:`lim.core.base.environment.WindModel`) on the
        reference track (heading 0 at the operating speed)."""
        p = self.params
        return WindModel(mean_speed_mps=p.wind_speed_mps, direction_deg=p.wind_direction_deg,
                         gust_std_mps=p.gust_std_mps,
                         gust_time_constant_s=p.gust_time_constant_s, seed=int(seed),
                         length_m=p.length_m, ship_speed_mps=self.operating_point.speed_mps,
                         event_rate_per_h=p.gust_events_per_h,
                         event_peak_mps=p.gust_event_peak_mps,
                         event_length_s=p.gust_event_length_s)

    def external_forces(self, seed: int, n_steps: int, dt_s: float) -> np.ndarray | None:
        """Earth-frame wind forces ``[X N, Y N, N N m]`` (n_steps, 3), or ``None`` in calm."""
        if not self.params.wind_active:
            return None
        return self.wind_model(seed).forces(n_steps, dt_s)

    def force_derivatives(self, state: np.ndarray, forces: np.ndarray) -> np.ndarray:
        s = np.asarray(state, dtype=float)
        f = np.asarray(forces, dtype=float)
        out = np.zeros_like(s)
        out[..., 3], out[..., 4], out[..., 5] = force_rates(s[..., 2], f[..., 0], f[..., 1],
                                                            f[..., 2], self.p_vector)
        return out

    def channel_defaults(self) -> dict[str, ChannelInfo]:
        """The paper's Table 1 per channel, the default trial lengths and the step analysis.

        Channel n: the set point drives the surge speed, so d(dx)/dt is observed and dx
        bounds the hold (the paper's 68 s at std 1); thrust goes with n^2, so the LIM's inputs
        are the pair [dn, dn^2 / (2 n0)] (the linear and the quadratic part of the thrust,
        each with its own gains); on this port/starboard-symmetric ship n drives neither dy
        nor dpsi. Channel delta: the yaw rate d(dpsi)/dt is observed and dpsi bounds the hold;
        the LIM's input is the pod angle command, through the servo's lag identified from the
        angle it reached (``servo``: the ship part estimated from that angle; the declared
        0.5 s when trials do not record it); the std-5-deg cells drive the servo against its
        15 deg/s rate limit, which no linear model follows (docs/actuator.md); dx (the speed
        lost in turns) is even in delta: not excited to first order.
        """
        return {
            "n": ChannelInfo("n", TABLE1_STD["n"], TABLE1_PERIOD_S["n"],
                             DEFAULT_DURATION_S["n"], step=1.0, observed="dx",
                             constrained="dx", dynamics_duration_s=600.0,
                             long_periods_s=LONG_PERIOD_S["n"], not_excited=("dy", "dpsi"),
                             input_map="pair"),
            "delta": ChannelInfo("delta", TABLE1_STD["delta"], TABLE1_PERIOD_S["delta"],
                                 DEFAULT_DURATION_S["delta"], step=2.0, observed="dpsi",
                                 constrained="dpsi", dynamics_duration_s=300.0,
                                 long_periods_s=LONG_PERIOD_S["delta"], not_excited=("dx",),
                                 input_map="servo",
                                 actuator_time_constant_s=self.params.delta_time_constant_s),
        }

    def combined_defaults(self) -> CombinedInfo:
        """Combined trials: both inputs vary, at Table 1 designs (n 0.8 x 20 s, delta 2 deg
        x 2 s), 200 s; 60 validate the merged LIM (28-37 of 40 passed screening on four
        blocks: 60 keep at least 40; 14-20 gave fits that moved by 10 points with the
        block), 40 more refine it. The pods steer by
        vectoring their thrust and by the lift of their housings in the slipstream, so the
        sway and yaw response to the pod angle grows with the thrust, ~ n^2: delta is
        scheduled by n (invisible to channel delta, which holds n, and by port/starboard
        symmetry to any linear term from dn into dy and dpsi). Along the track a turn costs
        u0 (1 - cos dpsi) per second, the kinematics no linear term carries: every merged
        model adds it to dx."""
        return CombinedInfo({"n": 0.8, "delta": 2.0}, {"n": 20.0, "delta": 2.0},
                            DEFAULT_DURATION_S["both"], 60, scheduled=(("delta", "n"),),
                            refine_seeds=40,
                            step_sizes={"n": (0.25, 0.5), "delta": (2.5, 5.0)},
                            turn_geometry=("dpsi", "dx"))

    def default_criteria(self) -> dict:
        return tomllib.loads(resources.files("lim.core.plants").joinpath(CRITERIA_FILE)
                             .read_text("utf-8"))

    def coupling(self) -> tuple[tuple[str, str, float], ...]:
        """dy' = v + u0 sin(dpsi): the cross-track deviation integrates the heading
        deviation, u0 pi / 180 m/s per deg (linearised at the operating point)."""
        return (("dpsi", "dy", self.operating_point.speed_mps * math.pi / 180.0),)

    def mpc_defaults(self) -> dict:
        """The MPC tuning of the ship (the command bands and rates are the declared ones:
        ``n`` in its design band 6..8 at 0.2 1/s, ``delta`` within +-35 deg at 15 deg/s).

        - tracking scales: ``dx`` 0.5 m, ``dy`` 0.5 m, ``dpsi`` 1 deg; block-move scales
          ``n`` 0.1, ``delta`` 1 deg (an error of one scale costs as much as a move of one).
          Softer than the first tuning (``dy`` 0.25 m, ``delta`` moves of 2 deg): that loop
          was fast enough that a model predicting a pod gain 40 % above the plant's, or
          a few degrees of phase lead at 0.1-0.2 rad/s (LIMs identified under noise, a
          current and gusts), drove the pods into a +-35 deg limit cycle; this one keeps
          every identified model of ``bench/mpc.py`` stable, at the price of a slower
          lateral approach (about 65 s instead of 45 s to within 0.5 m);
        - soft output bounds: ``dx`` +-10 m, ``dy`` +-5 m, ``dpsi`` +-5 deg;
        - observer: measurement std ``dx``, ``dy`` 0.05 m, ``dpsi`` 0.1 deg (a GPS and a
          compass at model scale, above the scenarios' 0.02 m and 0.05 deg); drift-rate
          random walk 0.002 m/s and 0.01 deg/s per sample; process std ``n`` 0.05,
          ``delta`` 0.5 deg;
        - divergence: ``|dx|``, ``|dy|`` > 50 m or ``|dpsi|`` > 45 deg stops a run.
        """
        return {
            "output_scale": {"dx": 0.5, "dy": 0.5, "dpsi": 1.0},
            "move_scale": {"n": 0.1, "delta": 1.0},
            "output_bounds": {"dx": (-10.0, 10.0), "dy": (-5.0, 5.0), "dpsi": (-5.0, 5.0)},
            "measurement_std": {"dx": 0.05, "dy": 0.05, "dpsi": 0.1},
            "disturbance_std": {"dx": 0.002, "dy": 0.002, "dpsi": 0.01},
            "process_std": {"n": 0.05, "delta": 0.5},
            "divergence_limits": {"dx": 50.0, "dy": 50.0, "dpsi": 45.0},
        }

    def operating_grid(self) -> tuple[dict, ...]:
        """n = 6.5, 7 and 7.5 rev/s: the points of the paper's band 6..8 whose campaign the
        band passes whole. At 6 and 8 the band clips half of each input of channel n and no
        trial passes screening; widen it for them (``--band n=5:9 --operating-points
        n=6,6.5,7,7.5,8``)."""
        return ({"n": 6.5}, {"n": 7.0}, {"n": 7.5})

    def scenarios(self) -> dict:
        """Underway replenishment beside a supply ship (``lng_scenarios/*.toml``): station
        keeping in a current and gusts, a longitudinal re-positioning, a lateral approach
        a speed change of the supply ship and a replenishment across the speed band."""
        folder = resources.files("lim.core.plants").joinpath("lng_scenarios")
        return {name: folder.joinpath(f"{name}.toml") for name in SCENARIOS}

    def reference_model(self, ts_s: float = 1.0, plain: bool = False) -> dict:
        """The ship linearised at its operating point (:mod:`lim.core.plants.lng_reference_lim`):
        the thrust map on ``n``, or plain ``dn`` (``plain``)."""
        return reference_lim(self, ts_s=ts_s, input_map="identity" if plain else "thrust")

    def with_current(self, speed_mps: float, direction_deg: float) -> LngCarrier:
        """The ship in a uniform current (``current_speed_mps``, ``current_direction_deg``)."""
        if not (math.isfinite(speed_mps) and speed_mps >= 0 and math.isfinite(direction_deg)):
            raise BadInput(f"speed must be >= 0 and finite, got {speed_mps!r}, "
                           f"{direction_deg!r}", param="current", value=speed_mps)
        return self.with_parameters(current_speed_mps=float(speed_mps),
                                    current_direction_deg=float(direction_deg))

    @property
    def prepares_commands(self) -> bool:
        """Only with a dead time on ``n`` (off by default)."""
        if type(self).prepare_commands is not LngCarrier.prepare_commands:
            return True
        return self.params.n_dead_time_s > 0

    def compiled_stepper(self):
        """The compiled RK4 stepper of :mod:`lim.core.plants._lng_step` (``None`` for a
        subclass with other dynamics)."""
        if type(self).derivatives is not LngCarrier.derivatives:
            return None
        # lazy: numba loads (or compiles) the stepper, 0.3-0.5 s; only the closed loop needs it
        from lim.core.plants._lng_step import LngStepper

        return LngStepper(self)

    def initial_state(self) -> np.ndarray:
        p = self.params
        return np.array([0.0, 0.0, 0.0, self.operating_point.speed_mps, 0.0, 0.0, p.n0,
                         math.radians(p.delta0_deg)])

    def derivatives(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        s = np.asarray(state, dtype=float)
        c = np.asarray(command, dtype=float)
        out = lng_rhs(s[..., 2], s[..., 3], s[..., 4], s[..., 5], s[..., 6], s[..., 7],
                      c[..., 0], np.radians(c[..., 1]), self.p_vector)
        return np.stack(out, axis=-1)

    def pose(self, state: np.ndarray):
        s = np.asarray(state)
        return s[..., 0], s[..., 1], s[..., 2]

    def valid(self, state: np.ndarray) -> np.ndarray:
        s = np.asarray(state)
        p = self.params
        with np.errstate(invalid="ignore"):
            return (np.all(np.isfinite(s), axis=-1)
                    & (s[..., 3] >= p.u_min_mps) & (s[..., 3] <= p.u_max_mps)
                    & (np.abs(s[..., 4]) <= p.v_max_mps)
                    & (np.abs(s[..., 5]) <= p.r_max_rad_s))

    def envelope_reason(self, state: np.ndarray) -> str:
        s = np.asarray(state, dtype=float)
        p = self.params
        if not p.u_min_mps <= s[3] <= p.u_max_mps:
            return f"surge speed u = {s[3]:.3g} m/s left [{p.u_min_mps}, {p.u_max_mps}] m/s"
        if abs(s[4]) > p.v_max_mps:
            return f"sway speed v = {s[4]:.3g} m/s beyond +-{p.v_max_mps} m/s"
        if abs(s[5]) > p.r_max_rad_s:
            return f"yaw rate r = {s[5]:.3g} rad/s beyond +-{p.r_max_rad_s} rad/s"
        return super().envelope_reason(state)

    def actuated(self, states: np.ndarray) -> np.ndarray:
        """Propeller rate [rev/s] and pod angle [deg] as the actuators reached them."""
        s = np.asarray(states)
        return np.stack([s[..., 6], np.degrees(s[..., 7])], axis=-1)

    def measurement_noise_std(self) -> np.ndarray:
        p = self.params
        return np.array([p.noise_dx_m, p.noise_dy_m, p.noise_dpsi_deg])

    def prepare_commands(self, commands: np.ndarray, dt_s: float) -> np.ndarray:
        """Apply the optional dead time on ``n``: the set point arrives ``n_dead_time_s`` late."""
        steps = int(round(self.params.n_dead_time_s / dt_s))
        if steps <= 0:
            return commands
        out = np.array(commands, dtype=float, copy=True)
        out[:, steps:, 0] = commands[:, :-steps, 0]
        out[:, :steps, 0] = self.params.n0
        return out

    def compiled_simulator(self):
        # lazy: numba loads (or compiles) the ship's kernel, 0.3-0.5 s; only a simulation needs it
        from lim.core.plants._lng_kernel import simulate_lng

        p = self.p_vector

        def run(commands, dt_s, state0, u0_mps, keep_states, forces=None):
            return simulate_lng(commands, dt_s, state0, u0_mps, p, self.params, keep_states,
                                forces)

        return run

    # --- steady states ----------------------------------------------------------------------
    def steady_speed(self, n: float) -> float:
        """Steady straight-line speed [m/s] at set point ``n`` [rev/s] and zero pod angle."""
        def surge(u):
            d = lng_rhs(0.0, u, 0.0, 0.0, n, 0.0, n, 0.0, self.p_vector)
            return d[3]
        if surge(1e-3) <= 0:
            raise BadInput(f"n = {n!r}: no forward steady speed (thrust below resistance)",
                           param="operating_point", value=n)
        return float(brentq(surge, 1e-3, 5.0, xtol=1e-12))

    def steady_speeds(self) -> dict[str, float]:
        """Steady speed [m/s] at the paper's set points 6, 7 and 8 (slow, half, full ahead)."""
        return {f"{n:g}": self.steady_speed(n) for n in (6.0, 7.0, 8.0)}

    def nomoto(self) -> dict[str, float]:
        """Second-order Nomoto model of yaw rate from the pod angle, linearised at n0.

        ``r / delta = K (1 + T3 s) / ((1 + T1 s)(1 + T2 s))`` from the sway-yaw Jacobian
        (central differences); ``T = T1 + T2 - T3`` is the first-order equivalent.

        Returns
        -------
        dict
            ``K_per_s`` (deg/s of yaw rate per deg of pod angle), ``K_nd`` (K L/U),
            ``T1_s``, ``T2_s``, ``T3_s``, ``T_s``, ``T_nd`` (T U/L).
        """
        s0 = self.initial_state()
        c0 = self.operating_inputs()
        idx = [4, 5]

        def rates(ds, k):
            sp, sm = s0.copy(), s0.copy()
            sp[k] += ds
            sm[k] -= ds
            return (self.derivatives(sp[None], c0[None])[0, idx]
                    - self.derivatives(sm[None], c0[None])[0, idx]) / (2 * ds)

        A = np.column_stack([rates(1e-6, k) for k in idx])
        b = rates(1e-6, 7)
        gain = -np.linalg.solve(A, b)[1]
        poles = np.linalg.eigvals(A)
        t1, t2 = sorted((-1.0 / poles).real, reverse=True)
        # zero of the r-channel: det([[A - sI, b], [c, 0]]) with c = [0, 1]
        zero = A[0, 0] - b[0] * A[1, 0] / b[1]
        t3 = -1.0 / zero
        u0, L = self.operating_point.speed_mps, self.params.length_m
        T = t1 + t2 - t3
        return {"K_per_s": float(gain), "K_nd": float(gain * L / u0), "T1_s": float(t1),
                "T2_s": float(t2), "T3_s": float(t3), "T_s": float(T),
                "T_nd": float(T * u0 / L)}

    def describe(self) -> dict:
        d = super().describe()
        d["nomoto"] = self.nomoto()
        d["parameters"] = self.parameters()
        d["parameter_sources"] = self.params.sources()
        return d
