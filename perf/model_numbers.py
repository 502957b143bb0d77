"""Operating-point and discrepancy numbers quoted in docs/MODEL.md, computed from PlantParams.

Run from the checkout::

    python perf/model_numbers.py

Every number in docs/MODEL.md's "Operating point" and "Discrepancies" sections is printed here.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydro_gym.dynamics import State, integrate, linearize  # noqa: E402
from hydro_gym.equilibrium import holding_voltage, on_stop  # noqa: E402
from hydro_gym.params import PlantParams  # noqa: E402


def pm_block(p: PlantParams) -> np.ndarray:
    """Linear (P, w_m) block of eqs (29)-(30) while the motor slips."""
    b, vt, dm = p.bulk_modulus_pa, p.total_volume, p.motor_displacement_m3_per_rad
    return np.array(
        [
            [-b * p.total_leakage / vt, -b * dm / vt],
            [dm / p.motor_inertia_kg_m2, -p.motor_damping_nm_s_per_rad / p.motor_inertia_kg_m2],
        ]
    )


def fmt_ev(ev: np.ndarray) -> str:
    return ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" if abs(z.imag) > 1e-9 else f"{z.real:.4g}" for z in ev)


def main() -> None:
    p = PlantParams()
    th = p.swash_stop_rad
    print("# Model numbers (hydro_gym.params.PlantParams defaults = Appendix II listing)")

    print("\n## Derived coefficients")
    print(f"Kp = w_rp N Ap Rp / pi            = {p.flow_coefficient:.5e} m^3/s")
    print(f"Vt = Vp + Vm                      = {p.total_volume:.4e} m^3")
    print(f"Ct = Clp + Clm                    = {p.total_leakage:.4e} m^3/(s Pa)")
    print(f"J  = Jd + Jsw                     = {p.shaft_inertia:.4e} kg m^2")
    print(f"B  = Bd + Bsw                     = {p.shaft_damping:.5f} N m s/rad")
    print(f"Tc = Tds + Tdc + Tswc             = {p.shaft_coulomb:.4f} N m")
    print(f"stop theta_max                    = {th:.6f} rad (15 deg); tan = {math.tan(th):.6f}")
    print(f"max flow Kp tan(theta_max)        = {p.flow_coefficient * math.tan(th):.5e} m^3/s")

    print("\n## Operating point (10 V, on the +15 deg stop)")
    ideal = p.flow_coefficient * math.tan(th) / p.motor_displacement_m3_per_rad
    print(f"ideal no-load speed Kp tan/Dm     = {ideal:.3f} rad/s")
    for load in (0.0, 5.0):
        ss = on_stop(p, 10.0, load)
        print(
            f"T_L = {load:3.1f} N m: i = {ss[State.CURRENT]:.5f} A (E/R), w_m = {ss[State.MOTOR_SPEED]:.4f} rad/s, "
            f"P = {ss[State.PRESSURE] / 1e6:.5f} MPa"
        )
    for w_rp in (150.0, 250.0):
        q = replace(p, pump_speed_rad_s=w_rp)
        print(f"w_rp = {w_rp:.0f} rad/s: no-load w_m at 10 V = {on_stop(q, 10.0)[State.MOTOR_SPEED]:.3f} rad/s")
    print(f"breakaway pressure Tmc/Dm         = {p.breakaway_pressure / 1e6:.5f} MPa")
    e_pos = p.resistance_ohm * (p.swash_coulomb_friction_nm + p.barrel_torque_s1_nm) / p.torque_constant_nm_per_a
    e_neg = -p.resistance_ohm * (p.swash_coulomb_friction_nm - p.barrel_torque_s1_nm) / p.torque_constant_nm_per_a
    e_odd = p.resistance_ohm * p.swash_coulomb_friction_nm / p.torque_constant_nm_per_a
    print(f"swashplate breakaway voltage      = +-{e_odd:.4f} V (R Tswc/Kt; default odd extension, no S1 at 0)")
    print(f"  with eqs (9)-(10) as printed    = +{e_pos:.4f} V / {e_neg:.4f} V (R (Tswc +- S1)/Kt; S1 biases it)")
    print(
        f"  printed form at 0 V: |-S1| = {p.barrel_torque_s1_nm} N m < Tswc = {p.swash_coulomb_friction_nm} N m"
        " -> held by friction"
    )

    print("\n## Time constants")
    print(
        f"electrical L/R                    = {p.electrical_time_constant * 1e3:.4f} "
        f"ms (pole {-1 / p.electrical_time_constant:.2f} 1/s)"
    )
    print(f"swashplate (Jd+Jsw)/(Bd+Bsw)      = {p.shaft_inertia / p.shaft_damping * 1e3:.4f} ms")
    print(f"motor Jm/Bm                       = {p.motor_inertia_kg_m2 / p.motor_damping_nm_s_per_rad * 1e3:.3f} ms")
    print(f"leak-down Vt/(beta Ct)            = {p.total_volume / (p.bulk_modulus_pa * p.total_leakage):.4f} s")
    # Electromechanical: with the swashplate free, eqs (26)-(27) give the pair of the DC-motor/swashplate
    a = np.array(
        [
            [-p.resistance_ohm / p.inductance_h, -p.back_emf_v_s_per_rad / p.inductance_h],
            [p.torque_constant_nm_per_a / p.shaft_inertia, -p.shaft_damping / p.shaft_inertia],
        ]
    )
    print(f"DC motor + swashplate (i, w_sw) eigenvalues (angle terms off): {fmt_ev(np.linalg.eigvals(a))} 1/s")
    em = p.shaft_inertia * p.resistance_ohm / (p.torque_constant_nm_per_a * p.back_emf_v_s_per_rad)
    print(f"electromechanical J R/(Kt Kb)     = {em * 1e3:.4f} ms")

    print("\n## Hydraulic mode (P, w_m) while the motor slips and the swashplate is held")
    print(f"{'beta':>9s} {'sqrt(b Dm^2/(Vt Jm))':>22s} {'eigenvalues':>24s} {'omega_d':>9s} {'zeta':>7s} {'f_d':>8s}")
    for beta in (1.0e9, 1.45e9, 5.0e9):
        q = replace(p, bulk_modulus_pa=beta)
        ev = np.linalg.eigvals(pm_block(q))
        wn = abs(ev[0])
        print(
            f"{beta / 1e9:6.2f}GPa {q.hydraulic_natural_frequency:17.3f} rad/s {fmt_ev(ev[:1]):>18s} (+-) "
            f"{abs(ev[0].imag):9.3f} {-ev[0].real / wn:7.4f} {abs(ev[0].imag) / (2 * math.pi):6.2f}Hz"
        )

    print("\n## Linearisation of the full 5-state model")
    ss = on_stop(p, 10.0)
    print("on the stop at 10 V: swashplate held (w_sw = dtheta = 0 rows), free states (i, P, w_m):")
    jac, _ = linearize(ss, np.array([10.0, 0.0]), p)
    sub = jac[np.ix_([0, 3, 4], [0, 3, 4])]
    print(f"  eigenvalues {fmt_ev(np.linalg.eigvals(sub))} 1/s")
    # Interior point with both bodies slipping: 7.5 deg, the motor at its steady slip for that flow.
    th0 = math.radians(7.5)
    dm, bm, ct = p.motor_displacement_m3_per_rad, p.motor_damping_nm_s_per_rad, p.total_leakage
    pr, wm = np.linalg.solve(np.array([[ct, dm], [dm, -bm]]), [p.flow_coefficient * math.tan(th0), p.motor_friction_nm])
    i0 = float(holding_voltage(p, th0, pr)) / p.resistance_ohm  # balances eq (27) without Coulomb friction
    x0 = np.array([i0, 1e-3, th0, pr, wm])  # w_sw slightly positive: slipping branch, smooth
    ev = np.linalg.eigvals(linearize(x0, np.array([p.resistance_ohm * i0, 0.0]), p)[0])
    print(
        f"interior, theta = 7.5 deg, i = {i0:.4f} A, P = {pr / 1e6:.4f} "
        f"MPa, w_m = {wm:.3f} rad/s (Coulomb terms constant):"
    )
    print(f"  eigenvalues {fmt_ev(ev)} 1/s")
    # Static swashplate stiffness including the pressure feedback through the hydraulic steady state.
    dpdth = bm * p.flow_coefficient / (ct * bm + dm**2)  # dP/dtheta at theta = 0 [Pa/rad]
    print(f"static dP/dtheta (theta = 0)      = {dpdth:.4e} Pa/rad")
    print(
        f"pressure torque gain Kp1 dP/dtheta = {p.pressure_torque_k1_nm_per_pa * dpdth:.4f} N m/rad "
        f"> S2 = {p.barrel_torque_s2_nm_per_rad} N m/rad: statically unstable (net "
        f"{p.pressure_torque_k1_nm_per_pa * dpdth - p.barrel_torque_s2_nm_per_rad:+.4f} N m/rad at P = 0)"
    )

    print("\n## Discrepancy numbers")
    d = p.n_pistons * p.piston_area_m2 * p.pitch_radius_m / math.pi
    print(f"eq (14) pump displacement at 15 deg = {d * math.tan(math.radians(15)):.4e} m^3/rad")
    print(f"eq (14) pump displacement at 20 deg = {d * math.tan(math.radians(20)):.4e} m^3/rad (Table 1: 1.95e-6)")
    deg = math.degrees(math.atan(1.95e-6 / d))
    print(f"angle at which eq (14) gives 1.95e-6 = {deg:.3f} deg")
    print(f"tan(15 deg)/(15 deg in rad) = {math.tan(th) / th:.5f} (listing's linear a43*x3 gives 2.3% less flow)")
    dia = 2 * math.sqrt(83.5e-4 / math.pi)
    print(
        f"Table 1 Ap = 83.5e-4 m^2: piston diameter {dia * 100:.2f} "
        f"cm on a {p.pitch_radius_m * 100:.2f} cm pitch radius; "
        f"listing 83.5e-6 m^2: {2 * math.sqrt(83.5e-6 / math.pi) * 1000:.2f} mm"
    )
    big = replace(p, piston_area_m2=83.5e-4)
    print(
        f"  Table 1 Ap would give Kp = {big.flow_coefficient:.4e} m^3/s, "
        f"ideal speed {big.flow_coefficient * math.tan(th) / dm:.1f} rad/s"
    )
    print(
        f"Table 1 Bd = 1.43: shaft damping {1.43 + p.swash_viscous_nm_s_per_rad:.3f} "
        f"vs {p.shaft_damping:.5f} N m s/rad; "
        f"(Jd+Jsw)/(Bd+Bsw) {p.shaft_inertia / (1.43 + p.swash_viscous_nm_s_per_rad) * 1e3:.3f} ms vs "
        f"{p.shaft_inertia / p.shaft_damping * 1e3:.3f} ms"
    )
    print(
        f"listing row a21, a23, a23: swashplate speed coefficient -S2/J "
        f"= {-p.barrel_torque_s2_nm_per_rad / p.shaft_inertia:.1f} 1/s "
        f"instead of -(Bd+Bsw)/J = {-p.shaft_damping / p.shaft_inertia:.2f} "
        f"1/s ({p.barrel_torque_s2_nm_per_rad / p.shaft_damping:.2f}x)"
    )
    tsc = p.shaft_coulomb + p.motor_friction_nm
    print(f"listing Tsc = Tdc+Tds+Tswc+Tmc = {tsc:.2f} N m, times (asw + am) in {{-2,...,2}} on the swashplate")
    print(f"eq (29) with C_tm = Clm only: {p.motor_leakage_m3_per_s_pa:.1e} vs Ct = {p.total_leakage:.2e} m^3/(s Pa)")
    q_tm = replace(p, pump_leakage_m3_per_s_pa=0.0)
    print(
        f"  steady P at 10 V with Ct = Clm: {on_stop(q_tm, 10.0)[State.PRESSURE] / 1e6:.5f} MPa, "
        f"w_m = {on_stop(q_tm, 10.0)[State.MOTOR_SPEED]:.4f} rad/s"
    )
    ss0 = on_stop(p, 10.0)
    kp2pt = p.pressure_torque_k2_nm_per_pa_rad * ss0[State.PRESSURE] * th
    print(f"even term Kp2 P theta at the 10 V point = {kp2pt:.4f} N m (S1 = {p.barrel_torque_s1_nm} N m)")

    # Reversal asymmetry measured on the 1 s start-up transient.
    def traj(e: float, q: PlantParams) -> np.ndarray:
        x = np.zeros(5)
        out = []
        for _ in range(200):
            x = integrate(x, [e, 0.0], q, dt=5e-3)
            out.append(x)
        return np.array(out)

    names = ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")
    for label, q in (
        ("paper (S1, Kp2)", p),
        ("S1 = 0", replace(p, barrel_torque_s1_nm=0.0)),
        ("Kp2 = 0", replace(p, pressure_torque_k2_nm_per_pa_rad=0.0)),
        ("S1 = Kp2 = 0", replace(p, barrel_torque_s1_nm=0.0, pressure_torque_k2_nm_per_pa_rad=0.0)),
    ):
        a, b = traj(10.0, q), traj(-10.0, q)
        rel = np.max(np.abs(a + b), axis=0) / np.max(np.abs(a), axis=0)
        print(
            f"reversal asymmetry max|x(+10V) + x(-10V)| / max|x|, {label:16s}: "
            + ", ".join(f"{n} {v:.3g}" for n, v in zip(names, rel, strict=True))
        )
        ta = np.argmax(a[:, 2] >= th) * 5e-3
        tb = np.argmax(b[:, 2] <= -th) * 5e-3
        print(f"    time to reach the stop: +10 V {ta * 1e3:.0f} ms, -10 V {tb * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
