"""Plant parameters of the hydraulic speed drive (Humaidi & Olewi, 2009), in SI units.

Every field states its unit and where its default comes from:

* ``Table 1``: the paper's Appendix I parameter table;
* ``listing``: the paper's Appendix II s-function listing;
* ``corrected``: Table 1 printed a value inconsistent with the rest of the model, and the
  listing's value is used instead (see ``docs/MODEL.md``, section "Discrepancies").

Variants are made with :func:`dataclasses.replace`, never by mutation::

    from dataclasses import replace
    hot_oil = replace(PlantParams(), bulk_modulus=1.0e9)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PlantParams"]


_MODELS = ("equations", "listing")


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0.0


def _non_negative(value: float) -> bool:
    return math.isfinite(value) and value >= 0.0


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the DC-motor-driven swashplate pump and hydraulic motor.

    Defaults are the paper's Appendix II listing, which is self-consistent; where Table 1
    disagrees, ``docs/MODEL.md`` explains the choice. Construction validates every field and
    raises :class:`ValueError` naming the offending field.
    """

    # --- DC motor (eqs 1-5) ---
    resistance_ohm: float = 4.83  # R, Table 1 and listing
    inductance_h: float = 0.0332  # L, Table 1 and listing
    torque_constant_nm_per_a: float = 2.27  # Kt, Table 1 and listing
    back_emf_v_s_per_rad: float = 2.27  # Kb, Table 1 and listing
    motor_rotor_inertia_kg_m2: float = 1.4e-3  # Jd, Table 1 and listing
    motor_viscous_nm_s_per_rad: float = 1.43e-3  # Bd, listing (Table 1 prints 1.43: corrected)
    motor_static_friction_nm: float = 0.0  # Tds, listing
    motor_coulomb_friction_nm: float = 0.0  # Tdc, listing
    # --- swashplate (eqs 7-13) ---
    swash_inertia_kg_m2: float = 1.06e-3  # Jsw, Table 1 and listing
    swash_viscous_nm_s_per_rad: float = 0.28  # Bsw, Table 1 and listing
    swash_coulomb_friction_nm: float = 0.36  # Tswc, listing (absent from Table 1)
    pressure_torque_k1_nm_per_pa: float = 7.46e-7  # Kp1, listing (absent from Table 1)
    pressure_torque_k2_nm_per_pa_rad: float = 8.3e-7  # Kp2, listing (absent from Table 1)
    barrel_torque_s1_nm: float = 0.096  # S1, listing (absent from Table 1)
    barrel_torque_s2_nm_per_rad: float = 2.36  # S2, listing (absent from Table 1)
    swash_stop_deg: float = 15.0  # +-15 deg stop: text, Fig 7 and listing (0.2618 rad)
    # --- pump flow (eqs 14-18) ---
    pump_speed_rad_s: float = 183.3  # w_rp, Table 1 and listing
    n_pistons: int = 9  # N, Table 1 and listing
    piston_area_m2: float = 83.5e-6  # Ap, listing (Table 1 prints 83.5e-4: corrected)
    pitch_radius_m: float = 0.0224  # Rp, Table 1 and listing
    pump_volume_m3: float = 3e-5  # Vp, Table 1 and listing
    pump_leakage_m3_per_s_pa: float = 4.3e-13  # Clp, Table 1 (C_tp) and listing
    # --- fluid ---
    bulk_modulus_pa: float = 1.45e9  # beta_e, Table 1 and listing
    # --- hydraulic motor (eqs 19-23) ---
    motor_displacement_m3_per_rad: float = 2.38e-6  # Dm, Table 1 and listing
    motor_inertia_kg_m2: float = 0.0016  # Jm, Table 1 and listing
    motor_leakage_m3_per_s_pa: float = 2e-13  # Clm (Table 1's C_tm), Table 1 and listing
    motor_damping_nm_s_per_rad: float = 0.044  # Bm, Table 1 and listing
    motor_friction_nm: float = 2.14  # Tmc (Table 1's T_fm), Table 1 and listing
    motor_volume_m3: float = 2.4e-4  # Vm, Table 1 and listing
    # --- drive and numerics (not in the paper) ---
    max_current_a: float = math.inf  # drive current limit; inf = paper's ideal voltage source
    stick_window_rad_s: float = 1e-6  # Karnopp zero-velocity window, see docs/MODEL.md
    # True: S1 sgn(theta) and Kp2 |P| theta, the odd extension of eqs (9)-(10) that makes reversal
    # exactly antisymmetric (identical to the paper for theta, P >= 0); False: eqs (9)-(10) as printed.
    odd_reversal: bool = True
    # "equations": eqs (26)-(30) of the text (the default; see hydro_gym.dynamics). "listing": the
    # Appendix II s-function as printed (S2 damping row, linear-angle flow, Tmc on the swashplate,
    # explicit sgn friction, the current-decided stop), with its one repair (BL's missing 5th row);
    # see hydro_gym.dynamics._rhs_listing and docs/MODEL.md, "The listing's model". Ignores
    # odd_reversal and stick_window_rad_s (the listing has neither).
    model: str = "equations"

    _POSITIVE = (
        "resistance_ohm",
        "inductance_h",
        "torque_constant_nm_per_a",
        "back_emf_v_s_per_rad",
        "swash_inertia_kg_m2",
        "pump_speed_rad_s",
        "piston_area_m2",
        "pitch_radius_m",
        "pump_volume_m3",
        "bulk_modulus_pa",
        "motor_displacement_m3_per_rad",
        "motor_inertia_kg_m2",
        "motor_volume_m3",
        "stick_window_rad_s",
    )

    def __post_init__(self) -> None:
        """Validate every field; raise ``ValueError`` naming the first bad one."""
        for f in dataclasses.fields(self):
            if f.name.startswith("_"):
                continue
            value = getattr(self, f.name)
            if f.name == "model":
                if value not in _MODELS:
                    raise ValueError(f"PlantParams.model must be one of {_MODELS}, got {value!r}")
                continue
            if f.name == "odd_reversal":
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"PlantParams.odd_reversal must be a bool, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"PlantParams.{f.name} must be a real number, got {value!r}")
            value = float(value)
            if math.isnan(value) or (math.isinf(value) and f.name != "max_current_a"):
                raise ValueError(f"PlantParams.{f.name} must be finite, got {value!r}")
            if f.name in self._POSITIVE and not _positive(value):
                raise ValueError(f"PlantParams.{f.name} must be positive, got {value!r}")
            if f.name not in self._POSITIVE and f.name != "max_current_a" and not _non_negative(value):
                raise ValueError(f"PlantParams.{f.name} must be non-negative, got {value!r}")
        if self.motor_rotor_inertia_kg_m2 < 0.0:
            raise ValueError("PlantParams.motor_rotor_inertia_kg_m2 must be non-negative")
        if not (self.max_current_a > 0.0):
            raise ValueError(f"PlantParams.max_current_a must be positive, got {self.max_current_a!r}")
        if not (0.0 < self.swash_stop_deg < 80.0):
            raise ValueError(
                f"PlantParams.swash_stop_deg must lie in (0, 80) deg for tan(theta) flow, got {self.swash_stop_deg!r}"
            )
        if int(self.n_pistons) != self.n_pistons or self.n_pistons < 1:
            raise ValueError(f"PlantParams.n_pistons must be a positive integer, got {self.n_pistons!r}")

    # ---- derived quantities (paper symbols) ----
    @property
    def swash_stop_rad(self) -> float:
        """The swashplate stop theta_max [rad]."""
        return math.radians(self.swash_stop_deg)

    @property
    def shaft_inertia(self) -> float:
        """Jd + Jsw [kg m^2], the inertia in eq (27)."""
        return self.motor_rotor_inertia_kg_m2 + self.swash_inertia_kg_m2

    @property
    def shaft_damping(self) -> float:
        """Bd + Bsw [N m s/rad], the damping in eq (27)."""
        return self.motor_viscous_nm_s_per_rad + self.swash_viscous_nm_s_per_rad

    @property
    def shaft_coulomb(self) -> float:
        """Tds + Tdc + Tswc [N m], the Coulomb friction in eq (27)."""
        return self.motor_static_friction_nm + self.motor_coulomb_friction_nm + self.swash_coulomb_friction_nm

    @property
    def flow_coefficient(self) -> float:
        """Kp = w_rp N Ap Rp / pi [m^3/s], eq (25)."""
        return self.pump_speed_rad_s * self.n_pistons * self.piston_area_m2 * self.pitch_radius_m / math.pi

    @property
    def total_volume(self) -> float:
        """Vt = Vp + Vm [m^3], eq (25)."""
        return self.pump_volume_m3 + self.motor_volume_m3

    @property
    def total_leakage(self) -> float:
        """Ct = Clp + Clm [m^3/(s Pa)], eq (25)."""
        return self.pump_leakage_m3_per_s_pa + self.motor_leakage_m3_per_s_pa

    @property
    def max_pump_displacement(self) -> float:
        """Pump displacement at the stop, N Ap Rp tan(theta_max) / pi [m^3/rad], eq (14)."""
        return self.n_pistons * self.piston_area_m2 * self.pitch_radius_m * math.tan(self.swash_stop_rad) / math.pi

    @property
    def breakaway_pressure(self) -> float:
        """Tmc / Dm [Pa]: the pressure at which the motor breaks away from rest."""
        return self.motor_friction_nm / self.motor_displacement_m3_per_rad

    @property
    def hydraulic_natural_frequency(self) -> float:
        """sqrt(beta Dm^2 / (Vt Jm)) [rad/s]: the pressure/motor-inertia mode."""
        stiffness = self.bulk_modulus_pa * self.motor_displacement_m3_per_rad**2 / self.total_volume
        return math.sqrt(stiffness / self.motor_inertia_kg_m2)

    @property
    def electrical_time_constant(self) -> float:
        """L / R [s]."""
        return self.inductance_h / self.resistance_ohm

    @property
    def is_listing(self) -> bool:
        """True for the Appendix II listing's model (``model="listing"``)."""
        return self.model == "listing"

    def to_dict(self) -> dict[str, float | str | bool]:
        """The public fields as a JSON-ready dict."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if not f.name.startswith("_")}
