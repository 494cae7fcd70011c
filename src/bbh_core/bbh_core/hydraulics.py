"""Hydraulic component models of the BBH valve-actuator pairs (thesis §3.2.1, §4.2.1).

Plain scalar functions in SI units so that they can be unit-tested one by
one and compiled by numba inside the plant kernel (:mod:`bbh_core.plant`).
Sign conventions: flow into the full-piston side is positive, piston
extension is positive.
"""
from __future__ import annotations

from ._jit import njit


@njit
def signed_sqrt_regularised(dp_pa: float, dp_reg_pa: float) -> float:
    """sign(dp)·sqrt(|dp|), smoothed below ``dp_reg_pa`` [Pa^0.5].

    Uses dp / (dp² + dp_reg²)^¼: odd, infinitely smooth, strictly increasing
    (so the orifice law stays invertible) and within 1% of sqrt(|dp|) once
    |dp| > 7·dp_reg.  The plain square-root law has an infinite slope at
    dp = 0, which makes the ODE stiff without bound when a valve closes.
    """
    return dp_pa / (dp_pa * dp_pa + dp_reg_pa * dp_reg_pa) ** 0.25


@njit
def valve_flow_m3_s(spool: float, load_pressure_pa: float, supply_pressure_pa: float,
                    return_pressure_pa: float, flow_coefficient: float,
                    dp_reg_pa: float) -> float:
    """Flow through the metering edge of the proportional valve [m³/s] (eq 3-5 / 4-7).

    ``spool`` is the normalised spool displacement X in [-1, 1].  X > 0
    connects the supply to the load port, Q = K_v X sqrt(P_s - P); X < 0
    connects the load port to tank, Q = K_v X sqrt(P - P_T).  The thesis
    writes only the supply branch since the circuit meters one side.
    """
    x = min(1.0, max(-1.0, spool))
    if x >= 0.0:
        return flow_coefficient * x * signed_sqrt_regularised(
            supply_pressure_pa - load_pressure_pa, dp_reg_pa)
    return flow_coefficient * x * signed_sqrt_regularised(
        load_pressure_pa - return_pressure_pa, dp_reg_pa)


@njit
def hose_pressure_drop_pa(flow_m3_s: float, loss_coefficient: float) -> float:
    """Pressure drop along the hose for a flow [Pa]: inverse of Q = K_h sqrt(ΔP) (eq 3-10)."""
    q = flow_m3_s / loss_coefficient
    return q * abs(q)


@njit
def friction_force_n(velocity_m_s: float, coulomb_n: float, viscous_n_s_per_m: float,
                     damping_n_s_per_m: float) -> float:
    """Seal and line friction F_f [N]: F_s = f_v·ẏ saturated at ±F_c (eqs 3-3, 3-4), plus b·ẏ.

    ``viscous_n_s_per_m`` is the thesis's steep low-speed slope f_v; the
    linear term ``damping_n_s_per_m`` (b) is the viscous part that eq 3-4
    leaves out (seal shear and laminar line loss), so that the load is
    damped above the ~mm/s where the Coulomb limit is reached.
    """
    fs = viscous_n_s_per_m * velocity_m_s
    if fs >= coulomb_n:
        fs = coulomb_n
    elif fs <= -coulomb_n:
        fs = -coulomb_n
    return fs + damping_n_s_per_m * velocity_m_s


@njit
def hydraulic_force_n(piston_pressure_pa: float, supply_pressure_pa: float,
                      piston_area_m2: float, annulus_area_m2: float,
                      friction_n: float) -> float:
    """Net actuator force F_h = P_c A_p - P_s A_a - F_f [N] (eq 3-1 / 4-5), regenerative circuit."""
    return piston_pressure_pa * piston_area_m2 - supply_pressure_pa * annulus_area_m2 - friction_n


@njit
def accumulator_gas_volume_m3(pressure_pa: float, mean_pressure_pa: float,
                              mean_gas_volume_m3: float, adiabatic_index: float) -> float:
    """Gas volume V at accumulator pressure P from V^n P = V_m^n P_m (eq 3-8) [m³]."""
    return mean_gas_volume_m3 * (mean_pressure_pa / pressure_pa) ** (1.0 / adiabatic_index)


@njit
def accumulator_pressure_pa(gas_volume_m3: float, mean_pressure_pa: float,
                            mean_gas_volume_m3: float, adiabatic_index: float) -> float:
    """Accumulator pressure P_a for a gas volume V (eq 3-8) [Pa]."""
    return mean_pressure_pa * (mean_gas_volume_m3 / gas_volume_m3) ** adiabatic_index


@njit
def hydraulic_capacitance_m3_per_pa(pressure_pa: float, trapped_oil_volume_m3: float,
                                    bulk_modulus_pa: float, has_accumulator: bool,
                                    mean_pressure_pa: float, mean_gas_volume_m3: float,
                                    initial_gas_volume_m3: float, adiabatic_index: float) -> float:
    """dV_stored/dP of the volume between valve and piston [m³/Pa].

    Oil and hose compressibility V_t/B (eq 4-6) plus, where fitted, the gas
    of the accumulator, -dV/dP = V/(n P) from eq 3-8 differentiated (eq 3-7).
    Below the pressure at which the gas fills the whole shell (V = V_0) the
    diaphragm rests on its seat and only the oil is compliant.  The inverse
    of this is the hydraulic elastance E_h of eq 3-13 / Paper 1 eq 13.
    """
    c = trapped_oil_volume_m3 / bulk_modulus_pa
    if has_accumulator and pressure_pa > 0.0:
        v_gas = accumulator_gas_volume_m3(pressure_pa, mean_pressure_pa, mean_gas_volume_m3,
                                          adiabatic_index)
        if v_gas < initial_gas_volume_m3:
            c += v_gas / (adiabatic_index * pressure_pa)
    return c


def elastance_n_per_m5(pressure_pa: float, trapped_oil_volume_m3: float, bulk_modulus_pa: float,
                       has_accumulator: bool, mean_pressure_pa: float, mean_gas_volume_m3: float,
                       initial_gas_volume_m3: float, adiabatic_index: float) -> float:
    """Hydraulic elastance E_h = dP/dV [N/m⁵] (eq 3-13 / Paper 1 eqs 13-14)."""
    return 1.0 / hydraulic_capacitance_m3_per_pa(
        pressure_pa, trapped_oil_volume_m3, bulk_modulus_pa, has_accumulator, mean_pressure_pa,
        mean_gas_volume_m3, initial_gas_volume_m3, adiabatic_index)


@njit
def backlash(previous_output: float, value: float, width: float) -> float:
    """Backlash (play) of total width ``width``: Fig 3.16 valve hysteresis model."""
    half = 0.5 * width
    if value - previous_output > half:
        return value - half
    if previous_output - value > half:
        return value + half
    return previous_output


@njit
def end_stop_force_n(position_m: float, velocity_m_s: float, travel_limit_m: float,
                     stiffness_n_per_m: float, damping_n_s_per_m: float) -> float:
    """Buffer force at either end of the stroke [N]; it only ever pushes back (Table 3.3)."""
    if position_m > travel_limit_m:
        f = -stiffness_n_per_m * (position_m - travel_limit_m) - damping_n_s_per_m * velocity_m_s
        return min(f, 0.0)
    if position_m < -travel_limit_m:
        f = -stiffness_n_per_m * (position_m + travel_limit_m) - damping_n_s_per_m * velocity_m_s
        return max(f, 0.0)
    return 0.0
