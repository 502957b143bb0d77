"""PlantParams: defaults, validation, derived quantities, immutability.

Tolerances: derived quantities are closed-form products of the listing values, so they are
compared to 1e-12 relative (a few ulps of float64 arithmetic in a different order).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace

import numpy as np
import pytest

from hydro_gym.dynamics import N_COEF, Coef, coefficients
from hydro_gym.params import PlantParams

REL = 1e-12  # relative tolerance for closed-form derived quantities (float64 rounding only)

PUBLIC_FIELDS = [f.name for f in dataclasses.fields(PlantParams) if not f.name.startswith("_")]


def test_defaults_are_the_listing_values() -> None:
    p = PlantParams()
    # Exact equality: these are literal constants copied from the Appendix II listing.
    assert p.motor_viscous_nm_s_per_rad == 1.43e-3  # listing Bd (Table 1 prints 1.43)
    assert p.piston_area_m2 == 83.5e-6  # listing Ap (Table 1 prints 83.5e-4)
    assert p.motor_static_friction_nm == 0.0 and p.motor_coulomb_friction_nm == 0.0  # Tds = Tdc = 0
    assert p.swash_coulomb_friction_nm == 0.36  # Tswc
    assert p.motor_friction_nm == 2.14  # Tmc
    assert p.swash_stop_deg == 15.0
    assert math.isinf(p.max_current_a)  # the paper's ideal voltage source


def test_derived_quantities() -> None:
    p = PlantParams()
    kp = 183.3 * 9 * 83.5e-6 * 0.0224 / math.pi  # listing: Kp = wre*N*Ap*Rp/pi
    assert p.flow_coefficient == pytest.approx(kp, rel=REL)
    assert p.flow_coefficient == pytest.approx(9.8218e-4, rel=1e-4)  # 5 significant figures
    assert p.total_volume == pytest.approx(3e-5 + 2.4e-4, rel=REL)  # Vt = Vp + Vm
    assert p.total_leakage == pytest.approx(4.3e-13 + 2e-13, rel=REL)  # Ct = Clp + Clm
    assert p.breakaway_pressure == pytest.approx(2.14 / 2.38e-6, rel=REL)  # Tmc / Dm
    assert p.breakaway_pressure == pytest.approx(0.8992e6, rel=1e-4)  # "0.90 MPa"
    # sqrt(beta Dm^2/(Vt Jm)) = 137.9 rad/s at 1.45 GPa (issue: "about 138").
    assert p.hydraulic_natural_frequency == pytest.approx(137.886, rel=1e-5)
    assert replace(p, bulk_modulus_pa=5e9).hydraulic_natural_frequency == pytest.approx(256.047, rel=1e-5)
    assert p.electrical_time_constant == pytest.approx(0.0332 / 4.83, rel=REL)
    assert p.shaft_inertia == pytest.approx(1.4e-3 + 1.06e-3, rel=REL)
    assert p.shaft_damping == pytest.approx(1.43e-3 + 0.28, rel=REL)
    assert p.shaft_coulomb == pytest.approx(0.36, rel=REL)
    # eq (14) at the 15 deg stop; Table 1's 1.95e-6 m^3/rad is eq (14) at 20 deg (see MODEL.md).
    d15 = 9 * 83.5e-6 * 0.0224 * math.tan(math.radians(15.0)) / math.pi
    assert p.max_pump_displacement == pytest.approx(d15, rel=REL)
    d20 = replace(p, swash_stop_deg=20.0).max_pump_displacement
    assert d20 == pytest.approx(1.95e-6, rel=5e-3)  # Table 1 prints 3 significant figures


def test_to_array_layout() -> None:
    p = PlantParams()
    a = coefficients(p)
    assert a.shape == (N_COEF,) and a.dtype == np.float64
    assert not a.flags.writeable  # the cached row cannot be mutated behind the dataclass's back
    # exact: to_array copies the derived values
    assert a[Coef.KFLOW] == p.flow_coefficient
    assert a[Coef.J] == p.shaft_inertia
    assert a[Coef.TC_SW] == p.shaft_coulomb
    assert a[Coef.THETA_MAX] == p.swash_stop_rad
    assert a[Coef.BETA] == p.bulk_modulus_pa
    assert coefficients(p) is a  # cached


def test_frozen() -> None:
    p = PlantParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.bulk_modulus_pa = 1.0e9  # type: ignore[misc]


def test_replace_variants() -> None:
    p = PlantParams()
    q = replace(p, bulk_modulus_pa=5.0e9, pump_speed_rad_s=250.0)
    assert q.bulk_modulus_pa == 5.0e9 and q.pump_speed_rad_s == 250.0
    assert p.bulk_modulus_pa == 1.45e9  # the original is untouched
    assert q.flow_coefficient == pytest.approx(p.flow_coefficient * 250.0 / 183.3, rel=REL)  # Kp is linear in w_rp
    assert coefficients(q)[Coef.BETA] == 5.0e9  # the replaced instance has its own cache
    assert coefficients(p)[Coef.BETA] == 1.45e9
    assert q != p and replace(q, bulk_modulus_pa=1.45e9, pump_speed_rad_s=183.3) == p
    with pytest.raises(ValueError, match="bulk_modulus_pa"):
        replace(p, bulk_modulus_pa=-1.0)  # replace validates too


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("bulk_modulus_pa", 0.0),
        ("bulk_modulus_pa", -1.45e9),
        ("motor_volume_m3", 0.0),
        ("pump_volume_m3", 0.0),
        ("motor_inertia_kg_m2", -1e-3),
        ("motor_inertia_kg_m2", 0.0),
        ("swash_inertia_kg_m2", -1e-3),
        ("motor_rotor_inertia_kg_m2", -1e-3),
        ("resistance_ohm", 0.0),
        ("inductance_h", -0.01),
        ("torque_constant_nm_per_a", 0.0),
        ("motor_displacement_m3_per_rad", 0.0),
        ("motor_friction_nm", -1.0),
        ("swash_coulomb_friction_nm", -0.1),
        ("motor_leakage_m3_per_s_pa", -1e-13),
        ("max_current_a", 0.0),
        ("max_current_a", -3.0),
        ("swash_stop_deg", 0.0),
        ("swash_stop_deg", 90.0),
        ("n_pistons", 0),
        ("n_pistons", 2.5),
        ("stick_window_rad_s", 0.0),
    ],
)
def test_impossible_values_raise_naming_the_field(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        PlantParams(**{name: value})


@pytest.mark.parametrize("name", PUBLIC_FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_raises_naming_the_field(name: str, bad: float) -> None:
    if name == "max_current_a" and bad == math.inf:
        PlantParams(max_current_a=math.inf)  # +inf is the documented "no limit"
        return
    with pytest.raises(ValueError, match=name):
        PlantParams(**{name: bad})


@pytest.mark.parametrize("bad", ["1.0", None, True, [1.0]])
def test_non_numbers_raise(bad: object) -> None:
    with pytest.raises(ValueError, match="bulk_modulus_pa"):
        PlantParams(bulk_modulus_pa=bad)  # type: ignore[arg-type]


def test_numpy_scalars_accepted() -> None:
    # Domain randomisation draws numpy floats; they must be accepted and give the same plant.
    q = PlantParams(bulk_modulus_pa=np.float64(2.0e9), pump_speed_rad_s=np.float32(200.0))
    assert coefficients(q)[Coef.BETA] == 2.0e9


def test_to_dict_round_trip() -> None:
    p = replace(PlantParams(), bulk_modulus_pa=3e9)
    d = p.to_dict()
    assert set(d) == set(PUBLIC_FIELDS)
    assert PlantParams(**d) == p
