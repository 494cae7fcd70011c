"""Plant model of the BBH1 bench rig: valve, accumulator, hose, cylinder and load (§3.2, §3.3).

Each valve-actuator pair of the regenerative circuit (Fig 3.5) drives a load
mass vertically against gravity, as on the bench of Fig 3.3.  State is
explicit (Drake LeafSystem style): one row of :data:`STATE_FIELDS` per
actuator, held in a numpy array the caller can read, copy and restore.

One control period is integrated by :meth:`BenchLegPlant.step_period` with
a fixed number of classical RK4 sub-steps while the analog output (the
motor-controller input voltage) is held, as the DAC holds it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import hydraulics as hy
from ._jit import njit
from .params import RobotParams

#: Names of the state columns, one row per actuator (SI units).
STATE_FIELDS = ('piston_position_m', 'piston_velocity_m_s', 'spool_position', 'spool_velocity_per_s',
                'valve_outlet_pressure_pa', 'backlash_output_a')
(S_Y, S_V, S_X, S_XD, S_P, S_B) = range(len(STATE_FIELDS))

# Parameter vector layout, one row per actuator.
(P_AP, P_AA, P_PS, P_PT, P_KV, P_DPREG, P_WV, P_ZV, P_KH, P_VT, P_B, P_HASACC, P_PM, P_VM, P_V0,
 P_N, P_FC, P_FV, P_TRAVEL, P_KSTOP, P_CSTOP, P_M, P_G, P_IRATED, P_UW, P_KMC, P_BV) = range(27)
N_PARAMS = 27

#: Outputs computed from the state, one row per actuator.
OUTPUT_FIELDS = ('piston_pressure_pa', 'valve_flow_m3_s', 'friction_force_n', 'hydraulic_force_n',
                 'valve_drive_a')
(O_PC, O_QV, O_FF, O_FH, O_I) = range(len(OUTPUT_FIELDS))


class PlantDivergedError(RuntimeError):
    """The integration produced a NaN or a runaway state; the run must stop."""


def parameter_matrix(robot: RobotParams) -> np.ndarray:
    """Pack the robot's parameters into the kernel's (n_actuators, N_PARAMS) array."""
    rows = []
    for a in robot.actuators:
        acc = a.accumulator
        row = np.zeros(N_PARAMS)
        row[P_AP], row[P_AA] = a.piston_area_m2, a.annulus_area_m2
        row[P_PS], row[P_PT] = robot.supply_pressure_pa, robot.return_pressure_pa
        row[P_KV], row[P_DPREG] = a.valve.flow_coefficient, a.valve.pressure_regularisation_pa
        row[P_WV], row[P_ZV] = a.valve.spool_natural_frequency_rad_s, a.valve.spool_damping_ratio
        row[P_KH], row[P_VT], row[P_B] = (a.hose_loss_coefficient, a.trapped_oil_volume_m3,
                                          a.bulk_modulus_pa)
        if acc is not None:
            row[P_HASACC] = 1.0
            row[P_PM], row[P_VM] = acc.mean_working_pressure_pa, acc.mean_gas_volume_m3
            row[P_V0], row[P_N] = acc.initial_gas_volume_m3, acc.adiabatic_index
        else:
            row[P_PM], row[P_VM], row[P_V0], row[P_N] = 1.0, 0.0, 0.0, 1.0
        row[P_FC], row[P_FV] = a.coulomb_friction_n, a.viscous_friction_n_s_per_m
        row[P_BV] = a.viscous_damping_n_s_per_m
        row[P_TRAVEL] = a.travel_limit_m
        row[P_KSTOP], row[P_CSTOP] = a.end_stop_stiffness_n_per_m, a.end_stop_damping_n_s_per_m
        row[P_M], row[P_G] = robot.rig.load_mass_kg, robot.rig.gravity_m_s2
        row[P_IRATED], row[P_UW] = a.valve.rated_current_a, a.valve.backlash_width_a
        row[P_KMC] = a.valve.motor_controller_gain_a_per_v
        rows.append(row)
    return np.array(rows)


@njit
def _piston_pressure(x, p) -> float:
    return x[S_P] - hy.hose_pressure_drop_pa(p[P_AP] * x[S_V], p[P_KH])


@njit
def _derivatives(x, p, spool_drive, dx) -> None:
    """dx/dt of one actuator for a held normalised spool drive (eqs 3-1..3-10)."""
    y, v, xs, xsd, pa = x[S_Y], x[S_V], x[S_X], x[S_XD], x[S_P]
    qa = p[P_AP] * v                                                  # eq 3-2
    pc = pa - hy.hose_pressure_drop_pa(qa, p[P_KH])                   # eq 3-10
    ff = hy.friction_force_n(v, p[P_FC], p[P_FV], p[P_BV])                     # eqs 3-3, 3-4
    fh = hy.hydraulic_force_n(pc, p[P_PS], p[P_AP], p[P_AA], ff)      # eq 3-1
    fstop = hy.end_stop_force_n(y, v, p[P_TRAVEL], p[P_KSTOP], p[P_CSTOP])
    qv = hy.valve_flow_m3_s(xs, pa, p[P_PS], p[P_PT], p[P_KV], p[P_DPREG])  # eq 3-5
    cap = hy.hydraulic_capacitance_m3_per_pa(pa, p[P_VT], p[P_B], p[P_HASACC] > 0.5, p[P_PM],
                                             p[P_VM], p[P_V0], p[P_N])
    dpa = (qv - qa) / cap                                             # eq 3-7 / 4-6
    if pa <= p[P_PT] and dpa < 0.0:                                   # cavitation floor
        dpa = 0.0
    dx[S_Y] = v
    dx[S_V] = (fh + fstop) / p[P_M] - p[P_G]
    dx[S_X] = xsd
    dx[S_XD] = p[P_WV] * p[P_WV] * (spool_drive - xs) - 2.0 * p[P_ZV] * p[P_WV] * xsd  # eq 3-6
    dx[S_P] = dpa
    dx[S_B] = 0.0


@njit
def integrate_period(state, params, drive_volts, n_substeps, dt_s) -> bool:
    """Advance every actuator by one control period in place; False on divergence.

    ``state`` (n, 6), ``params`` (n, N_PARAMS), ``drive_volts`` (n,) held
    motor-controller input voltages.  The backlash acts on the drive current
    (K_mc u_c, §3.2.1.2) and is updated once, since the input is held.
    """
    n = state.shape[0]
    h = dt_s / n_substeps
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    tmp = np.empty(6)
    for a in range(n):
        x = state[a]
        p = params[a]
        current = p[P_KMC] * drive_volts[a]
        x[S_B] = hy.backlash(x[S_B], current, p[P_UW])
        spool_drive = x[S_B] / p[P_IRATED]
        for _ in range(n_substeps):
            _derivatives(x, p, spool_drive, k1)
            for i in range(6):
                tmp[i] = x[i] + 0.5 * h * k1[i]
            _derivatives(tmp, p, spool_drive, k2)
            for i in range(6):
                tmp[i] = x[i] + 0.5 * h * k2[i]
            _derivatives(tmp, p, spool_drive, k3)
            for i in range(6):
                tmp[i] = x[i] + h * k3[i]
            _derivatives(tmp, p, spool_drive, k4)
            for i in range(6):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            if x[S_P] < p[P_PT]:
                x[S_P] = p[P_PT]
        for i in range(6):
            if not np.isfinite(x[i]):
                return False
        if abs(x[S_Y]) > p[P_TRAVEL] + 0.05 or abs(x[S_V]) > 50.0 or x[S_P] > 10.0 * p[P_PS]:
            return False
    return True


@njit
def _outputs(state, params, out) -> None:
    for a in range(state.shape[0]):
        x = state[a]
        p = params[a]
        pc = _piston_pressure(x, p)
        ff = hy.friction_force_n(x[S_V], p[P_FC], p[P_FV], p[P_BV])
        out[a, O_PC] = pc
        out[a, O_QV] = hy.valve_flow_m3_s(x[S_X], x[S_P], p[P_PS], p[P_PT], p[P_KV], p[P_DPREG])
        out[a, O_FF] = ff
        out[a, O_FH] = hy.hydraulic_force_n(pc, p[P_PS], p[P_AP], p[P_AA], ff)
        out[a, O_I] = x[S_B]


@dataclass
class PlantSnapshot:
    """Ground truth of all actuators at one instant; arrays have shape (n_actuators,)."""

    time_s: float
    piston_position_m: np.ndarray
    piston_velocity_m_s: np.ndarray
    spool_position: np.ndarray
    valve_outlet_pressure_pa: np.ndarray
    piston_pressure_pa: np.ndarray
    valve_flow_m3_s: np.ndarray
    friction_force_n: np.ndarray
    hydraulic_force_n: np.ndarray
    valve_drive_a: np.ndarray
    # multibody rigs only (None on bench_leg)
    body_pose: Optional[np.ndarray] = None            # (3,) [x_m, y_m, pitch_rad]
    body_velocity: Optional[np.ndarray] = None        # (3,) [m/s, m/s, rad/s]
    joint_names: Optional[tuple] = None               # names of joint_position entries
    joint_position: Optional[np.ndarray] = None       # (n_joints,) [rad or m]
    joint_velocity: Optional[np.ndarray] = None       # (n_joints,) [rad/s or m/s]
    spring_extension_m: Optional[np.ndarray] = None   # (n_legs,) l_s = l_GF' - l_GF
    heel_angle_rad: Optional[np.ndarray] = None       # sensors.encoder_joints [rad] (heels, §4.1)
    contact_force_n: Optional[np.ndarray] = None      # (n_feet, 2) [tangential, normal]
    foot_position_m: Optional[np.ndarray] = None      # (n_feet, 2) [x, y]
    in_contact: Optional[np.ndarray] = None           # (n_feet,) bool
    energy_j: Optional[dict] = None                   # conservative energy terms [J]


class BenchLegPlant:
    """BBH1 bench rig: each actuator lifts its load mass (rig ``bench_leg``).

    Inputs: motor-controller voltages [V], shape (n_actuators,), held for one
    control period.  State: :attr:`state`, shape (n_actuators, 6), columns
    :data:`STATE_FIELDS`.
    """

    def __init__(self, robot: RobotParams):
        if robot.integration_scheme != 'rk4':
            raise ValueError(f'timing.integration_scheme {robot.integration_scheme!r}: the '
                             'bench_leg plant integrates with rk4 only')
        self.robot = robot
        self.params = parameter_matrix(robot)
        self.dt_s = robot.control_period_s
        self.n_substeps = robot.integration_substeps
        self.state = np.zeros((len(robot.actuators), len(STATE_FIELDS)))
        self.time_s = 0.0
        self.period_index = 0
        self._out = np.zeros((len(robot.actuators), len(OUTPUT_FIELDS)))
        self.reset()

    def equilibrium_pressure_pa(self) -> np.ndarray:
        """Piston pressure that holds the load at rest: (P_s A_a + M g) / A_p [Pa]."""
        p = self.params
        return (p[:, P_PS] * p[:, P_AA] + p[:, P_M] * p[:, P_G]) / p[:, P_AP]

    def reset(self) -> None:
        """Load at rest at the initial position, pressure in static balance, valve closed."""
        self.state[:] = 0.0
        self.state[:, S_Y] = self.robot.rig.initial_position_m
        self.state[:, S_P] = self.equilibrium_pressure_pa()
        self.time_s = 0.0
        self.period_index = 0

    def step_period(self, drive_volts: np.ndarray) -> None:
        """Integrate one control period with the given held voltages.

        :raises PlantDivergedError: on NaN or runaway state (the state is left
            as it was before the step).
        """
        before = self.state.copy()
        ok = integrate_period(self.state, self.params, np.asarray(drive_volts, dtype=float),
                              self.n_substeps, self.dt_s)
        if not ok:
            bad = self.state.copy()
            self.state[:] = before
            raise PlantDivergedError(
                f'plant diverged in period {self.period_index} (t = {self.time_s:.3f} s): '
                f'state {bad.tolist()} with drive {list(drive_volts)} V')
        self.period_index += 1
        self.time_s = self.period_index * self.dt_s

    def snapshot(self) -> PlantSnapshot:
        """Ground truth at the current time (copies)."""
        _outputs(self.state, self.params, self._out)
        s, o = self.state, self._out
        return PlantSnapshot(self.time_s, s[:, S_Y].copy(), s[:, S_V].copy(), s[:, S_X].copy(),
                             s[:, S_P].copy(), o[:, O_PC].copy(), o[:, O_QV].copy(),
                             o[:, O_FF].copy(), o[:, O_FH].copy(), o[:, O_I].copy())

    def piston_pressure_pa(self) -> np.ndarray:
        """P_c of each actuator [Pa], shape (n_actuators,)."""
        _outputs(self.state, self.params, self._out)
        return self._out[:, O_PC].copy()

    def link_segments(self) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
        """Schematic of each leg as named world-frame segments [m] (x forward, y up).

        Per actuator ``i`` (drawn side by side, one stroke apart along x): the
        barrel hangs from the clamped body at y = 0 down to y = -stroke; the
        piston sits at y = -stroke/2 - piston_position (0 = mid-stroke,
        + = extension, §3.1.3.1); the rod, one stroke long, runs from the piston
        down to the foot, drawn as a short horizontal pad.  Only the stroke is
        a real dimension; the rest is drawing convention, not geometry.
        """
        segments = []
        for i, a in enumerate(self.robot.actuators):
            x = i * a.stroke_m
            piston_y = -0.5 * a.stroke_m - float(self.state[i, S_Y])
            foot_y = piston_y - a.stroke_m
            half_pad = 0.25 * a.stroke_m
            segments.append((f'{a.name}_cylinder', (x, 0.0), (x, -a.stroke_m)))
            segments.append((f'{a.name}_rod', (x, piston_y), (x, foot_y)))
            segments.append((f'{a.name}_foot', (x - half_pad, foot_y), (x + half_pad, foot_y)))
        return segments


def make_plant(robot: RobotParams):
    """The plant for ``robot.rig.kind``, chosen by the params file, never by the robot name.

    :raises ValueError: naming the rig when no plant implements it.
    """
    if robot.rig.kind == 'bench_leg':
        return BenchLegPlant(robot)
    from .params import ROBOT_RIGS
    from .robots import RobotPlant               # multibody robots (fixed_body, vertical, ...)
    if robot.rig.kind not in ROBOT_RIGS:
        raise ValueError(f'no plant implements rig {robot.rig.kind!r} (robot.rig); available: '
                         f'bench_leg, {", ".join(ROBOT_RIGS)}')
    return RobotPlant(robot)
