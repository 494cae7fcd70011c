"""Hopper state estimator: sensors of one control period -> :class:`HopperEstimate`.

Inputs per period (all SI, from bbh_hw): actuator positions [m] and piston
pressures [Pa] (n_actuators,), heel encoder angles [rad] (n_legs,; BBH2) and
the body pitch [rad] from the IMU (0 on rigs without one).

Outputs (see :class:`HopperEstimate`): spring displacement per leg (BBH2
eqs 4-1..4-4, BBH1 accumulator gas state), actuator force (Paper 3 eq 17),
average and roll leg positions (§4.3.1), virtual leg CoG→foot (§5.3.2),
stance/flight per leg and hop events (:mod:`.contact`).

Which leg model runs is chosen by the parameter ``estimator.leg_kind``
(``articulated`` = BBH2, ``telescopic`` = BBH1), never by robot name.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..params import ParamSpec, ParamsError, RobotParams, validate
from .contact import HopEvent, LegPhaseDetector
from .kinematics import (AccumulatorLegSpring, ArticulatedLegGeometry, ArticulatedLegKinematics,
                         HipCrank, legs_state)
from .signals import FilteredDerivative

LEG_KINDS = ('articulated', 'telescopic')


@dataclass
class HopperEstimate:
    """Estimated hopper state of one control period.

    Per-actuator arrays have shape (n_actuators,), per-leg arrays (n_legs,).
    Foot positions are relative to the body CoG in the world frame
    (x forward, y up) [m], shape (n_legs, 2).  The virtual leg is CoG → mean
    foot tip; its angle is measured from the downward vertical, + when the
    foot is ahead of the CoG [rad].
    """

    time_s: float
    piston_position_m: np.ndarray
    piston_velocity_m_s: np.ndarray
    piston_pressure_pa: np.ndarray
    actuator_force_n: np.ndarray
    spring_displacement_m: np.ndarray
    spring_velocity_m_s: np.ndarray
    average_position_m: float
    roll_position_m: float
    average_velocity_m_s: float
    roll_velocity_m_s: float
    stance: np.ndarray
    foot_position_m: np.ndarray
    virtual_leg_length_m: float
    virtual_leg_angle_rad: float
    body_pitch_rad: float
    hop_count: int
    last_touchdown_s: float
    last_lift_off_s: float
    last_stance_duration_s: float
    last_flight_time_s: float
    last_apex_height_m: float
    last_touchdown_velocity_m_s: float
    events: tuple[HopEvent, ...] = field(default_factory=tuple)


def estimator_specs(prefix: str = 'estimator') -> list[ParamSpec]:
    """Parameter schema of :class:`HopperEstimator` (thesis values as defaults where given)."""
    p = prefix
    f = lambda n, d, **kw: ParamSpec(f'{p}.{n}', 'float', d, **kw)  # noqa: E731
    return [
        ParamSpec(f'{p}.leg_kind', 'str', 'articulated (BBH2, eqs 4-1..4-4) or telescopic '
                  '(BBH1, accumulator compliance)', choices=LEG_KINDS),
        ParamSpec(f'{p}.leg_actuators', 'str[]', 'leg actuator names, one per leg '
                  '(roll = first - second)'),
        ParamSpec(f'{p}.hip_actuator', 'str', 'hip/body actuator name, empty = none', default=''),
        ParamSpec(f'{p}.heel_joints', 'str[]', 'JointState names of the heel encoders, one per '
                  'leg (articulated legs only)', default=['']),
        f('crank_m', 'l_AD = l_BC [m] (§4.1)', default=0.030, minimum=0.0,
          exclusive_minimum=True),
        f('thigh_m', 'l_AB = l_DC [m] (§4.1)', default=0.240, minimum=0.0,
          exclusive_minimum=True),
        f('spring_arm_m', 'l_BG = l_EF [m] (§4.1)', default=0.075, minimum=0.0,
          exclusive_minimum=True),
        f('shank_m', 'l_GF = l_BE [m] (§4.1)', default=0.150, minimum=0.0,
          exclusive_minimum=True),
        f('bend_sign', '+1: shank turns counter-clockwise from the thigh (x forward, y up); '
          '-1 mirrored', default=1.0, minimum=-1.0, maximum=1.0),
        f('foot_tip_along_foot_m', 'foot tip from the heel joint E along E->F [m] (negative: '
          'the toe lies on the far side of E from the spring anchor F)', default=0.0),
        f('foot_tip_normal_m', 'foot tip offset normal to E->F [m]', default=0.0),
        f('telescopic_leg_length_m', 'hip joint to foot tip at mid-stroke [m] (telescopic)',
          default=0.4, minimum=0.0, exclusive_minimum=True),
        ParamSpec(f'{p}.hip_position_in_body_m', 'float[]',
                  'hip joint A relative to the body CoG in the body frame [x, y] [m]',
                  default=[0.0, 0.0]),
        f('thigh_angle_at_mid_rad', 'thigh (A->B, or telescopic leg) direction from the body '
          'x axis with the hip actuator at mid-stroke [rad]', default=-math.pi / 2),
        ParamSpec(f'{p}.hip_base_point_m', 'float[]', 'hip actuator cylinder end on the body, '
                  'body frame with origin at the hip joint A [x, y] [m]', default=[0.0, 0.0]),
        ParamSpec(f'{p}.hip_rod_point_m', 'float[]', 'hip actuator rod end on the thigh, thigh '
                  'frame (origin A, x along A->B) [x, y] [m]', default=[0.0, 0.0]),
        f('hip_mid_stroke_length_m', 'hip actuator pin-to-pin length at mid-stroke [m]',
          default=0.24, minimum=0.0, exclusive_minimum=True),
        f('on_threshold_m', 'flight -> stance when l_s rises above this [m]', default=1.0e-3,
          minimum=0.0, exclusive_minimum=True),
        f('off_threshold_m', 'stance -> flight when l_s falls below this [m]', default=0.3e-3,
          minimum=0.0, exclusive_minimum=True),
        f('min_phase_s', 'shortest stance or flight accepted [s]', default=0.02, minimum=0.0),
        f('velocity_window_s', 'stance time over which the touchdown velocity is fitted [s]',
          default=0.02, minimum=0.0, exclusive_minimum=True),
        f('velocity_cutoff_hz', 'low-pass cut-off of the differentiated signals [Hz]',
          default=50.0, minimum=0.0, exclusive_minimum=True),
        f('attitude_time_constant_s', 'IMU pitch filter: time constant with which the '
          'orientation corrects the integrated gyro [s] (PitchFilter)', default=1.0,
          minimum=0.0, exclusive_minimum=True),
    ]


class HopperEstimator:
    """Turns the sensor readings of each period into a :class:`HopperEstimate`."""

    def __init__(self, robot: RobotParams, values: Mapping[str, Any], prefix: str = 'estimator'):
        v = validate({k: x for k, x in values.items() if k.startswith(prefix + '.')},
                     estimator_specs(prefix))
        self.prefix = prefix
        names = list(robot.actuator_names)
        self.robot = robot
        self.dt_s = robot.control_period_s
        legs = list(v[f'{prefix}.leg_actuators'])
        for n in legs:
            if n not in names:
                raise ParamsError(f'{prefix}.leg_actuators', f'{n!r} is not an actuator; '
                                                             f'actuators: {", ".join(names)}')
        if not legs:
            raise ParamsError(f'{prefix}.leg_actuators', 'name at least one leg actuator')
        hip = v[f'{prefix}.hip_actuator']
        if hip and hip not in names:
            raise ParamsError(f'{prefix}.hip_actuator', f'{hip!r} is not an actuator; '
                                                        f'actuators: {", ".join(names)}')
        self.leg_index = np.array([names.index(n) for n in legs], dtype=int)
        self.hip_index = names.index(hip) if hip else None
        self.n_legs = len(legs)
        self.leg_kind = v[f'{prefix}.leg_kind']
        self.heel_joints = tuple(v[f'{prefix}.heel_joints'])
        if self.leg_kind == 'articulated' and (len(self.heel_joints) != self.n_legs
                                               or not all(self.heel_joints)):
            raise ParamsError(f'{prefix}.heel_joints', f'articulated legs need one heel '
                                                       f'encoder joint name per leg '
                                                       f'({self.n_legs}), got '
                                                       f'{list(self.heel_joints)}')
        hip_pos = v[f'{prefix}.hip_position_in_body_m']
        if len(hip_pos) != 2:
            raise ParamsError(f'{prefix}.hip_position_in_body_m', f'needs [x, y], got {hip_pos}')
        self.hip_in_body_m = np.array(hip_pos, dtype=float)
        bend = v[f'{prefix}.bend_sign']
        if bend not in (-1.0, 1.0):
            raise ParamsError(f'{prefix}.bend_sign', f'must be 1.0 or -1.0, got {bend}')
        self.bend_sign = bend
        self.kin = ArticulatedLegKinematics(ArticulatedLegGeometry(
            v[f'{prefix}.crank_m'], v[f'{prefix}.thigh_m'], v[f'{prefix}.spring_arm_m'],
            v[f'{prefix}.shank_m']))
        self.tip_along_m = v[f'{prefix}.foot_tip_along_foot_m']
        self.tip_normal_m = v[f'{prefix}.foot_tip_normal_m']
        self.telescopic_length_m = v[f'{prefix}.telescopic_leg_length_m']
        self.thigh_mid_rad = v[f'{prefix}.thigh_angle_at_mid_rad']
        self.hip_crank = None
        if self.hip_index is not None:
            for key in ('hip_base_point_m', 'hip_rod_point_m'):
                if len(v[f'{prefix}.{key}']) != 2:
                    raise ParamsError(f'{prefix}.{key}', f'needs [x, y], got '
                                                         f'{list(v[prefix + "." + key])}')
            try:
                self.hip_crank = HipCrank(v[f'{prefix}.hip_base_point_m'],
                                          v[f'{prefix}.hip_rod_point_m'],
                                          v[f'{prefix}.hip_mid_stroke_length_m'],
                                          self.thigh_mid_rad)
            except ValueError as exc:
                raise ParamsError(f'{prefix}.hip_rod_point_m', str(exc)) from None
            if abs(self.hip_crank.mid_error_m) > 1e-3:
                apart = self.hip_crank.l_mid + self.hip_crank.mid_error_m
                raise ParamsError(f'{prefix}.hip_mid_stroke_length_m',
                                  f'the hip points are {apart:.4f} m apart at '
                                  f'thigh_angle_at_mid_rad, not {self.hip_crank.l_mid} m')
        acts = robot.actuators
        self.piston_area_m2 = np.array([a.piston_area_m2 for a in acts])
        self.annulus_area_m2 = np.array([a.annulus_area_m2 for a in acts])
        self.supply_pressure_pa = robot.supply_pressure_pa
        self._supply_force_n = self.supply_pressure_pa * self.annulus_area_m2   # P_s A_a
        # eq 17 per actuator in plain floats: (A_p, P_s A_a) pairs
        self._force_terms = list(zip(self.piston_area_m2.tolist(), self._supply_force_n.tolist()))
        self._leg_list = self.leg_index.tolist()
        self._hip_xy = (float(self.hip_in_body_m[0]), float(self.hip_in_body_m[1]))
        if self.leg_kind == 'telescopic':
            leg_acts = [acts[i] for i in self.leg_index]
            missing = [a.name for a in leg_acts if a.accumulator is None]
            if missing:
                raise ParamsError(f'{prefix}.leg_kind', f'telescopic legs need an accumulator; '
                                                        f'{", ".join(missing)} has none')
            self.gas_spring = AccumulatorLegSpring(
                [a.piston_area_m2 for a in leg_acts], [a.annulus_area_m2 for a in leg_acts],
                robot.supply_pressure_pa,
                [a.accumulator.precharge_pressure_pa for a in leg_acts],
                [a.accumulator.initial_gas_volume_m3 for a in leg_acts],
                [a.accumulator.mean_working_pressure_pa for a in leg_acts],
                [a.accumulator.adiabatic_index for a in leg_acts])
        on, off = v[f'{prefix}.on_threshold_m'], v[f'{prefix}.off_threshold_m']
        if not off < on:
            raise ParamsError(f'{prefix}.off_threshold_m', f'must be below on_threshold_m '
                                                           f'({on}), got {off}')
        g = robot.rig.gravity_m_s2
        self.detectors = [LegPhaseDetector(i, on, off, v[f'{prefix}.min_phase_s'],
                                           v[f'{prefix}.velocity_window_s'], g)
                          for i in range(self.n_legs)]
        fc = v[f'{prefix}.velocity_cutoff_hz']
        self._d_piston = FilteredDerivative(self.dt_s, fc)
        self._d_spring = FilteredDerivative(self.dt_s, fc)

    @property
    def needs_heel_angles(self) -> bool:
        return self.leg_kind == 'articulated'

    def reset(self) -> None:
        self._d_piston.reset()
        self._d_spring.reset()
        for d in self.detectors:
            d.reset()

    def spring_displacement_m(self, piston_position_m: np.ndarray,
                              piston_pressure_pa: np.ndarray,
                              heel_angle_rad: np.ndarray | None) -> np.ndarray:
        """l_s per leg [m], shape (n_legs,)."""
        if self.leg_kind == 'articulated':
            return self.kin.spring_displacement_m(piston_position_m[self.leg_index],
                                                  heel_angle_rad)
        return self.gas_spring.spring_displacement_m(piston_pressure_pa[self.leg_index])

    def foot_positions_m(self, piston_position_m: np.ndarray, heel_angle_rad,
                         body_pitch_rad: float) -> np.ndarray:
        """Foot tips relative to the CoG in the world frame [m], shape (n_legs, 2)."""
        phi = self.thigh_mid_rad if self.hip_crank is None else \
            self.hip_crank.thigh_angle_rad(float(piston_position_m[self.hip_index]))
        y = piston_position_m[self.leg_index]
        if self.leg_kind == 'articulated':
            feet = self.kin.foot_tip_in_hip_m(y, heel_angle_rad, np.full(self.n_legs, phi),
                                              self.bend_sign, self.tip_along_m,
                                              self.tip_normal_m)
        else:
            length = self.telescopic_length_m + y
            feet = np.stack([length * math.cos(phi), length * math.sin(phi)], axis=-1)
        body = feet + self.hip_in_body_m
        c, s = math.cos(body_pitch_rad), math.sin(body_pitch_rad)
        return np.stack([c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1]],
                        axis=-1)

    def update(self, t_s: float, piston_position_m, piston_pressure_pa,
               heel_angle_rad=None, body_pitch_rad: float = 0.0) -> HopperEstimate:
        """Estimate for the period at ``t_s`` [s]; see the module docstring for the inputs.

        Plain-float arithmetic per leg: this runs once per 1 ms period.

        :raises ValueError: for wrongly sized or non-finite inputs.
        """
        y = np.asarray(piston_position_m, dtype=float)
        p = np.asarray(piston_pressure_pa, dtype=float)
        n_act = len(self.piston_area_m2)
        if y.shape != (n_act,) or p.shape != (n_act,):
            raise ValueError(f'need {n_act} positions and pressures, got {y.shape}, {p.shape}')
        if self.needs_heel_angles:
            if heel_angle_rad is None:
                raise ValueError('articulated legs need heel encoder angles')
            heel = heel_angle_rad.tolist() if type(heel_angle_rad) is np.ndarray \
                and heel_angle_rad.dtype == np.float64 else [float(a) for a in heel_angle_rad]
            if len(heel) != self.n_legs:
                raise ValueError(f'need {self.n_legs} heel angles, got {len(heel)}')
        else:
            heel = None
        ys = y.tolist()
        ps = p.tolist()
        ok = math.isfinite(sum(ys) + sum(ps) + body_pitch_rad + (sum(heel) if heel else 0.0))
        if not ok:
            raise ValueError(f'non-finite sensor reading at t={t_s}: positions {y.tolist()}, '
                             f'pressures {p.tolist()}, heel {heel}, pitch {body_pitch_rad}')
        vel = self._d_piston.update(y)
        force = np.array([pi * ap - fs                                  # Paper 3 eq 17
                          for pi, (ap, fs) in zip(ps, self._force_terms)])
        yl = [ys[i] for i in self._leg_list]
        phi = self.thigh_mid_rad if self.hip_crank is None else \
            self.hip_crank.thigh_angle_rad(ys[self.hip_index])
        cp, sp = math.cos(body_pitch_rad), math.sin(body_pitch_rad)
        hx, hy = self._hip_xy
        if self.leg_kind == 'articulated':
            # kinematics.legs_state: leg_state of every leg and the foot tips, one call
            ls_arr = np.empty(self.n_legs)
            feet_arr = np.empty((self.n_legs, 2))
            alpha = heel_angle_rad if type(heel_angle_rad) is np.ndarray and \
                heel_angle_rad.dtype == np.float64 else np.array(heel)
            legs_state(y, self.leg_index, alpha, phi, self.bend_sign, self.tip_along_m,
                       self.tip_normal_m, self.kin.legs_state_consts, hx, hy, cp, sp, ls_arr,
                       feet_arr)
            ls = ls_arr.tolist()
            feet = feet_arr.tolist()
            feet_x, feet_y = [f[0] for f in feet], [f[1] for f in feet]
        else:
            ls = self.gas_spring.spring_displacement_m(p[self.leg_index]).tolist()
            feet_x, feet_y = [], []
            for i in range(self.n_legs):
                length = self.telescopic_length_m + yl[i]
                bx, by = length * math.cos(phi) + hx, length * math.sin(phi) + hy
                feet_x.append(cp * bx - sp * by)
                feet_y.append(sp * bx + cp * by)
            ls_arr = np.array(ls)
            feet_arr = np.array([feet_x, feet_y]).T.copy()
        ls_vel = self._d_spring.update(ls_arr)
        vs = vel.tolist()
        vl = [vs[i] for i in self._leg_list]
        two = self.n_legs >= 2
        events = []
        for i, det in enumerate(self.detectors):
            ev = det.update(t_s, ls[i], feet_x[i])
            if ev is not None:
                events.append(ev)
        mx = sum(feet_x) / self.n_legs
        my = sum(feet_y) / self.n_legs
        latest = self.detectors[0]
        for d in self.detectors[1:]:
            if d.last_touchdown_s > latest.last_touchdown_s or \
                    not math.isfinite(latest.last_touchdown_s):
                latest = d
        return HopperEstimate(
            time_s=t_s, piston_position_m=y, piston_velocity_m_s=vel, piston_pressure_pa=p,
            actuator_force_n=force, spring_displacement_m=ls_arr, spring_velocity_m_s=ls_vel,
            average_position_m=sum(yl) / self.n_legs,
            roll_position_m=yl[0] - yl[1] if two else 0.0,
            average_velocity_m_s=sum(vl) / self.n_legs,
            roll_velocity_m_s=vl[0] - vl[1] if two else 0.0,
            stance=np.array([d.stance for d in self.detectors], dtype=bool),
            foot_position_m=feet_arr,
            virtual_leg_length_m=math.hypot(mx, my),
            virtual_leg_angle_rad=math.atan2(mx, -my),
            body_pitch_rad=body_pitch_rad,
            hop_count=min([d.hops for d in self.detectors]),
            last_touchdown_s=latest.last_touchdown_s, last_lift_off_s=latest.last_lift_off_s,
            last_stance_duration_s=latest.last_stance_duration_s,
            last_flight_time_s=latest.last_flight_time_s,
            last_apex_height_m=latest.last_apex_height_m,
            last_touchdown_velocity_m_s=latest.last_touchdown_velocity_m_s,
            events=tuple(events))


def pitch_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Planar body pitch [rad], nose-up positive, from an IMU orientation (REP-103 frames).

    The body x axis (forward) in the world frame is R·[1, 0, 0]; pitch is its
    elevation atan2(f_z, hypot(f_x, f_y)).
    """
    fx = 1.0 - 2.0 * (y * y + z * z)
    fy = 2.0 * (x * y + w * z)
    fz = 2.0 * (x * z - w * y)
    return math.atan2(fz, math.hypot(fx, fy))

