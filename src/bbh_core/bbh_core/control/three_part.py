"""'Three-part' balance controller of BBH2 while hopping (thesis §5.3.2, Raibert style).

Reads the estimator's hopper state (``state.hopper``, a
:class:`~bbh_core.estimation.HopperEstimate`): stance/flight, the virtual leg
(body CoG -> mean foot tip, angle from the downward vertical, + = foot ahead),
hop events (touchdown: flight time and apex g T_f^2/8; lift-off: stance
duration T_s and the forward velocity at touchdown) and the body pitch.

1. **Hopping height** (§5.3.2.1).  At each touchdown the leg actuator's
   extension velocity demand for the coming stance is (eq 5-39)

       q_n,d = K_h1 sqrt(h_d) + K_h2 (sqrt(h_d) - sqrt(h_n-1,a))

   with h_n-1,a the CoG apex height above the ground of the flight that just
   ended: mean CoG height over the foot at its lift-off and touchdown plus the
   estimator's ballistic apex g T_f^2 / 8.  In stance q_n,d is integrated to
   the average leg position demand; in flight the demand returns to
   mid-stroke (0).  The legs follow on the modal loop (average mode PI, eq
   5-40, K_p, K_i of Table 5.3; roll and limits from ``modal.*``).
2. **Forward velocity by foot placement** (§5.3.2.2).  At each lift-off, from
   the stance just ended (touchdown velocity v_n-1, stance duration T_s,n-1):
   x_TD = v T_s / 2 (eq 5-41), theta_n-1 = asin(x_TD / l_0) (eq 5-42),
   theta_n,d = theta_n-1 - K_l (v_d - v_n-1) (eqs 5-43, 5-44).  The foot is
   placed relative to the whole-robot CoM, which lies ``com_offset_m``
   (body frame) from the body CoG the estimator's virtual leg starts at; the
   angle demand is converted to the virtual leg.
3. **Body attitude** (§5.3.2.3).  In stance the hip levels the body.

Sign of eq 5-44: with the estimator's angle (+ = foot ahead of the CoG) a
forward speed-up needs the foot further back, so ``velocity_gain_rad_s_per_m``
K_l > 0 enters with a minus sign (negative feedback); the thesis gives no K_l
value.  Derivation of the default: a foot placed dx ahead of the neutral point
changes the forward velocity over one hop by about dv = -(g T_hop / l_0) dx
(the mean horizontal ground force over the hop cycle is M g dx / l_0), so one
hop corrects the fraction a = g T_hop K_l of an error.  The velocity used is
that of the previous touchdown (one hop old), so v_n+1 = v_n + a (v_d - v_n-1):
z^2 - z + a = 0 has a double root at z = 0.5 for a = 0.25, the fastest
non-oscillating choice; with T_hop = 1/3 s (3 Hz), K_l = 0.25/(9.81/3) = 0.076.

**Hip: torque servos realised through a position-controlled hydraulic
actuator.**  The thesis's hip is a torque source (eqs 5-45, 5-46); BBH2's hip
is a valve-controlled cylinder on a 100 mm crank, i.e. a velocity source
(valve flow / piston area) inside the modal hip PI position loop.  Both servos
are therefore written as a thigh-angle demand phi_d (thigh to body x axis),
mapped through the crank, L(phi_d) - L_mid, to the hip actuator position
demand (the crank geometry is the robot's ``actuators.<hip>`` mount).

* Stance, eq 5-46: with Table 5.3's K_b1 = 1e5 N m/rad, K_b2 = 9e3 N m s/rad
  and the body's inertia about the hip joint I_b = 0.68 kg m^2 (config
  mechanism.body: 0.204 + 12.23 (0.1917^2 + 0.0444^2)) the servo is heavily
  overdamped (zeta = K_b2 / (2 sqrt(K_b1 I_b)) = 17): a fast pole at
  K_b2 / I_b = 1.3e4 rad/s, which simply stops any body rotation, and a slow
  one at lambda_b = K_b1 / K_b2 = 11 1/s, d(theta_b)/dt = -lambda_b theta_b.
  Realised as a hip rate demand: each period phi_d follows
  ``attitude_rate_gain`` x the measured change of body pitch (with the leg
  planted, turning the hip by d theta_b cancels the body's rotation: the fast
  pole) plus (1 - exp(-w_a dt)) (theta_b - theta_ref), where the reference
  theta_ref starts at the touchdown pitch and decays to theta_b,d at lambda_b
  (the slow pole); w_a = ``attitude_bandwidth_rad_s``.  Only K_b1/K_b2 acts;
  the torque is whatever the position loop needs, up to the actuator's
  P_s A_p reach.  A full rate gain (1.0, K_b2 -> infinity) chatters at ~25 Hz
  against the hip loop's lag; 0.5 is used.
* Flight, eq 5-45: K_l1 = 100 N m/rad, K_l2 = 0.02 N m s/rad on the
  I_r = 0.083 kg m^2 reduced leg-body inertia is a sqrt(K_l1/I_r) = 35 rad/s,
  almost undamped (zeta ~ 0.004) servo.  Here phi_d moves at that bandwidth
  (first order, well damped) towards the thigh angle at which the measured
  virtual leg would have the demanded angle (one Newton step through the
  geometry: d theta_l / d phi = (r . s) / |r|^2, r the foot from the CoG and
  s the foot from the hip joint).  K_l1 / K_l2 only set that bandwidth.

Additions the full BBH2 model needs (not in §5.3.2), each a parameter:

* ``min_flight_s``: the unloaded leg spring rings in flight (foot 0.125 kg on
  9.62 N/mm) by more than the estimator's 1 mm stance threshold; stance
  detections that soon after a lift-off are ignored.
* ``min_stance_s``: stances shorter than this (impact bounces) do not update
  the foot placement.
* ``leg_return_time_constant_s``: the return to mid-length in flight is a
  first-order decay, not a step (a step rings the spring).
* ``leg_overload_margin_m``: landing loads above the leg actuator's
  P_s (A_p - A_a) = 800 N push the leg in against the open valve; the stance
  demand is kept within this margin of the measured leg position, so that the
  recovery is not a full-flow thrust pumping energy into the next hop.
* ``velocity_integral_gain_rad_s_per_m``: a per-hop integral of the
  touchdown-velocity error into the neutral angle.  BBH2's stance is not
  symmetric: with the toe under the CoM at touchdown one stance pushes the
  CoM forward by ~0.16 m/s (measured, 5 mm drop), so the neutral point of
  eq 5-41 is offset.

**Status (measured in-process, planar rig, mu = 0.8, 5 mm drop, shipped
configs):** the robot makes two clean hops (stances 0.22, 0.29 s, flights
0.19, 0.18 s, 2.1-2.5 Hz, |pitch| < 0.17 rad) and falls at 1.47 s (the PI
position hold alone falls at 1.13 s from the same drop).  What fails: each stance leaves angular
momentum and forward velocity (the GRF of the articulated leg does not pass
through the CoM: the leg actuator's stroke moves the body along ~45 deg, the
heel spring along ~135 deg), the body pitches by 0.1-0.3 rad in flight, and
the next landing overloads hip and leg.  See test_three_part.py.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..estimation.kinematics import HipCrank
from ..params import ParamSpec, ParamsError, RobotParams
from .modal import ModalLoop, _sub, modal_specs


class ThreePartController:
    """Hopping height + foot placement + body attitude (§5.3.2) on the modal loop.

    State: phase (stance/flight) and the leg / hip position demands, the
    figures of the last hop (:attr:`last_apex_height_m` etc.) and the leg angle
    demand :attr:`leg_angle_demand_rad` for the next touchdown.
    """

    name = 'three_part'

    def __init__(self, loop: ModalLoop, crank: HipCrank, hip_in_body_m, com_offset_m,
                 height_gain_1: float, height_gain_2: float, height_demand_m: float,
                 leg_length_m: float, velocity_gain: float, velocity_demand_m_s: float,
                 attitude_stiffness: float, attitude_damping: float, pitch_demand_rad: float,
                 min_stance_s: float, max_leg_angle_rad: float, gravity_m_s2: float,
                 attitude_bandwidth_rad_s: float, leg_angle_bandwidth_rad_s: float,
                 min_flight_s: float,
                 leg_return_time_constant_s: float, attitude_rate_gain: float,
                 velocity_integral_gain: float, leg_overload_margin_m: float,
                 initial_neutral_offset_rad: float = 0.0):
        self.loop = loop
        self.crank = crank
        self.hip_in_body_m = np.asarray(hip_in_body_m, dtype=float)
        self.com_offset_m = np.asarray(com_offset_m, dtype=float)
        self.k_h1, self.k_h2, self.h_d = height_gain_1, height_gain_2, height_demand_m
        self.l_0 = leg_length_m
        self.k_l = velocity_gain
        self.velocity_demand_m_s = velocity_demand_m_s
        self.attitude_rate_per_s = attitude_stiffness / attitude_damping   # lambda_b
        self.pitch_demand_rad = pitch_demand_rad
        self.max_leg_angle_rad = max_leg_angle_rad
        self.g = gravity_m_s2
        self.dt_s = loop.dt_s
        self.min_stance_s = min_stance_s
        self.min_flight_s = min_flight_s
        self.attitude_rate_gain = attitude_rate_gain
        self.k_li = velocity_integral_gain
        self.leg_overload_margin_m = leg_overload_margin_m
        self.initial_neutral_offset_rad = initial_neutral_offset_rad
        self._leg_return = math.exp(-self.dt_s / leg_return_time_constant_s)
        self._attitude_blend = 1.0 - math.exp(-attitude_bandwidth_rad_s * self.dt_s)
        self._leg_angle_blend = 1.0 - math.exp(-leg_angle_bandwidth_rad_s * self.dt_s)
        self.reset()

    # ------------------------------------------------------------------ set-up
    @classmethod
    def specs(cls, prefix: str = 'three_part') -> list[ParamSpec]:
        p = prefix
        f = lambda n, d, **kw: ParamSpec(f'{p}.{n}', 'float', d, **kw)  # noqa: E731
        return [
            f('height_gain_1', 'K_h1 of eq 5-39 [m^0.5/s] (Table 5.3)', minimum=0.0),
            f('height_gain_2', 'K_h2 of eq 5-39 [m^0.5/s] (Table 5.3)', minimum=0.0),
            f('height_demand_m', 'h_d: CoG apex height above the ground [m] (§5.3.2.1)',
              minimum=0.0, exclusive_minimum=True),
            f('kp_per_m', 'leg (average position) proportional gain K_p [1/m] (eq 5-40)',
              minimum=0.0),
            f('ki_per_s_m', 'leg (average position) integral gain K_i [1/(s m)] (eq 5-40)',
              minimum=0.0),
            f('leg_length_m', 'l_0: nominal virtual leg length [m] (eq 5-42)', minimum=0.0,
              exclusive_minimum=True),
            f('velocity_gain_rad_s_per_m', 'K_l of eq 5-43 [rad s/m], applied as negative '
              'feedback (see the module docstring)', minimum=0.0),
            f('velocity_demand_m_s', 'v_d: forward velocity demand at touchdown [m/s] '
              '(eq 5-43)'),
            f('attitude_stiffness_n_m_per_rad', 'K_b1 of eq 5-46 [N m/rad] (Table 5.3)',
              minimum=0.0),
            f('attitude_damping_n_m_s_per_rad', 'K_b2 of eq 5-46 [N m s/rad] (Table 5.3)',
              minimum=0.0, exclusive_minimum=True),
            f('pitch_demand_rad', 'theta_b,d: body pitch demand [rad] (eq 5-46)'),
            ParamSpec(f'{p}.com_offset_m', 'float[]', 'whole-robot CoM relative to the body '
                      'CoG, body frame [x, y] [m] (foot placement reference)'),
            f('attitude_rate_gain', 'fraction of the measured body rotation the hip follows '
              'each period in stance (the K_b2 term of eq 5-46, see the module docstring)',
              minimum=0.0, maximum=1.0),
            f('velocity_integral_gain_rad_s_per_m', 'per-hop integral of the touchdown velocity '
              'error into the neutral leg angle [rad s/m] (not in the thesis, see the module '
              'docstring)', minimum=0.0),
            f('leg_overload_margin_m', 'in stance the leg demand stays within this of the '
              'measured average leg position [m] (a leg pushed in by an overload is not '
              'driven back at full valve opening)', minimum=0.0, exclusive_minimum=True),
            f('initial_neutral_offset_rad', 'start value of the neutral leg angle offset (the '
              'velocity integral) [rad]', default=0.0),
            f('min_flight_s', 'after a lift-off, stance detections are ignored for this long '
              '(the unloaded leg spring rings in flight) [s]', minimum=0.0),
            f('leg_return_time_constant_s', 'time constant of the return to mid-length in '
              'flight [s]', minimum=0.0, exclusive_minimum=True),
            f('min_stance_s', 'stances shorter than this (impact bounces) leave the hop '
              'figures unchanged [s]', minimum=0.0),
            f('max_leg_angle_rad', 'limit of the touchdown leg angle demand [rad]',
              minimum=0.0, exclusive_minimum=True),
            f('attitude_bandwidth_rad_s', 'fast pole of the stance attitude servo realised by '
              'the hip position loop [rad/s] (eq 5-46, see the module docstring)', minimum=0.0,
              exclusive_minimum=True),
            f('leg_angle_bandwidth_rad_s', 'bandwidth of the flight leg angle servo [rad/s] '
              '(eq 5-45: sqrt(K_l1 / I_r))', minimum=0.0, exclusive_minimum=True),
        ] + modal_specs('modal')

    @classmethod
    def from_values(cls, values: Mapping[str, Any], robot: RobotParams) -> 'ThreePartController':
        """Hip crank, thigh angle at mid-stroke and body CoG from ``robot`` (config geometry).

        :raises ParamsError: naming the key when the robot lacks the hip mount or
            the mechanism, or ``com_offset_m`` is not [x, y].
        """
        v = _sub(values, cls.specs(cls.name))
        p = cls.name
        loop = ModalLoop.from_values(v, robot, 'modal',
                                     average_gains=(v[f'{p}.kp_per_m'], v[f'{p}.ki_per_s_m']))
        if loop.hip is None:
            raise ParamsError('modal.hip_actuator', 'three_part needs the hip actuator')
        hip = robot.actuators[loop.hip]
        mech = robot.mechanism
        if hip.mount is None or mech is None:
            raise ParamsError('modal.hip_actuator', f'{hip.name!r} has no mount geometry '
                                                    '(actuators.*.base_point_m etc.)')
        thigh = next((b for b in mech.bodies[1:] if b.name == hip.mount.rod_body), None)
        if thigh is None or thigh.parent != mech.bodies[0].name:
            raise ParamsError('modal.hip_actuator', f'{hip.name!r} must drive a body jointed '
                                                    f'to {mech.bodies[0].name!r}')
        crank = HipCrank(hip.mount.base_point_m, hip.mount.rod_point_m,
                         hip.mount.mid_stroke_length_m,
                         thigh.joint_angle_rad + thigh.initial_position)
        com = v[f'{p}.com_offset_m']
        if len(com) != 2:
            raise ParamsError(f'{p}.com_offset_m', f'needs [x, y], got {list(com)}')
        return cls(loop, crank, -np.asarray(mech.bodies[0].com_m, dtype=float), com,
                   v[f'{p}.height_gain_1'], v[f'{p}.height_gain_2'], v[f'{p}.height_demand_m'],
                   v[f'{p}.leg_length_m'], v[f'{p}.velocity_gain_rad_s_per_m'],
                   v[f'{p}.velocity_demand_m_s'], v[f'{p}.attitude_stiffness_n_m_per_rad'],
                   v[f'{p}.attitude_damping_n_m_s_per_rad'], v[f'{p}.pitch_demand_rad'],
                   v[f'{p}.min_stance_s'], v[f'{p}.max_leg_angle_rad'],
                   robot.rig.gravity_m_s2, v[f'{p}.attitude_bandwidth_rad_s'],
                   v[f'{p}.leg_angle_bandwidth_rad_s'],
                   v[f'{p}.min_flight_s'], v[f'{p}.leg_return_time_constant_s'],
                   v[f'{p}.attitude_rate_gain'], v[f'{p}.velocity_integral_gain_rad_s_per_m'],
                   v[f'{p}.leg_overload_margin_m'], v[f'{p}.initial_neutral_offset_rad'])

    def reset(self) -> None:
        self.loop.reset()
        self.pitch_reference_rad = 0.0
        self.hip_angle_demand_rad = None
        self._last_pitch_rad = 0.0
        self.stance = False
        self.leg_demand_m = 0.0
        self.hip_demand_m = 0.0
        self.leg_velocity_demand_m_s = self.k_h1 * math.sqrt(self.h_d)   # first hop: h_a = h_d
        self.neutral_offset_rad = self.initial_neutral_offset_rad
        self.leg_angle_demand_rad = self._placement_angle_rad(0.0, 0.0, 0.0)
        self.last_apex_height_m = math.nan
        self.last_lift_off_height_m = math.nan
        self.hops = 0
        self.lift_off_s = -math.inf
        self.stance_pending = None

    # ------------------------------------------------------------------ the three parts
    def _com_offset_world(self, pitch_rad: float) -> np.ndarray:
        c, s = math.cos(pitch_rad), math.sin(pitch_rad)
        x, y = self.com_offset_m
        return np.array([c * x - s * y, s * x + c * y])

    def _placement_angle_rad(self, v_m_s: float, stance_s: float, pitch_rad: float) -> float:
        """Virtual-leg angle demand for the next touchdown (eqs 5-41..5-44)."""
        x_td = 0.5 * v_m_s * stance_s                                         # eq 5-41
        theta = math.asin(max(-1.0, min(1.0, x_td / self.l_0)))               # eq 5-42
        theta += -self.k_l * (self.velocity_demand_m_s - v_m_s)               # eqs 5-43, 5-44
        theta += self.neutral_offset_rad
        theta = max(-self.max_leg_angle_rad, min(self.max_leg_angle_rad, theta))
        # the foot is placed relative to the whole-robot CoM; convert to the virtual leg
        x_cog = self.l_0 * math.sin(theta) + float(self._com_offset_world(pitch_rad)[0])
        return math.asin(max(-1.0, min(1.0, x_cog / self.l_0)))

    def _height_velocity_m_s(self, h_a: float) -> float:
        """Leg extension velocity demand for the coming stance (eq 5-39) [m/s]."""
        sd = math.sqrt(self.h_d)
        sa = math.sqrt(h_a) if math.isfinite(h_a) and h_a > 0.0 else sd
        return self.k_h1 * sd + self.k_h2 * (sd - sa)

    def _on_events(self, est) -> None:
        for ev in est.events:
            if ev.leg != 0:                  # legs move together: one leg's events per hop
                continue
            if ev.kind == 'touchdown':
                if self.stance_pending is False:
                    continue                 # inside min_flight_s: a ringing spring, not a landing
                h_td = -float(np.mean(est.foot_position_m[:, 1]))
                if ev.flight_time_s >= self.min_flight_s and math.isfinite(
                        self.last_lift_off_height_m):
                    self.last_apex_height_m = 0.5 * (h_td + self.last_lift_off_height_m) \
                        + ev.apex_height_m
                    self.leg_velocity_demand_m_s = self._height_velocity_m_s(
                        self.last_apex_height_m)
                # else (the first drop, a bounce): keep the last demand (first: h_a = h_d)
            elif ev.kind == 'lift_off':
                self.hops += 1
                self.last_lift_off_height_m = -float(np.mean(est.foot_position_m[:, 1]))
                v = ev.touchdown_velocity_m_s
                if math.isfinite(v) and ev.stance_duration_s >= self.min_stance_s:
                    self.neutral_offset_rad -= self.k_li * (self.velocity_demand_m_s - v)
                    self.neutral_offset_rad = max(-self.max_leg_angle_rad, min(
                        self.max_leg_angle_rad, self.neutral_offset_rad))
                    self.leg_angle_demand_rad = self._placement_angle_rad(
                        v, ev.stance_duration_s, est.body_pitch_rad)

    def _geometry(self, est, y_hip: float):
        """(phi [rad], d theta_l / d phi) of the present pose."""
        phi = self.crank.thigh_angle_rad(y_hip)
        pitch = est.body_pitch_rad
        c, s = math.cos(pitch), math.sin(pitch)
        r = np.mean(est.foot_position_m, axis=0)                    # foot from the CoG, world
        hx, hy = self.hip_in_body_m
        sv = r - np.array([c * hx - s * hy, s * hx + c * hy])       # foot from the hip joint
        dtheta_dphi = float(r @ sv) / float(r @ r)
        return phi, dtheta_dphi

    def update(self, state, t_s: float) -> np.ndarray:
        est = state.hopper
        if est is None:
            raise ValueError('three_part needs the estimator (controller input hopper_state)')
        if self.hip_angle_demand_rad is None:
            self.hip_angle_demand_rad = self.crank.thigh_angle_rad(
                float(state.piston_position_m[self.loop.hip]))
            self._last_pitch_rad = est.body_pitch_rad
        stance = bool(np.any(est.stance))
        if stance and not self.stance and t_s - self.lift_off_s < self.min_flight_s:
            stance = False                                 # spring ringing in flight
        self.stance_pending = stance if stance != self.stance or est.events else None
        self._on_events(est)
        y_hip = float(state.piston_position_m[self.loop.hip])
        phi, dtheta_dphi = self._geometry(est, y_hip)
        if self.stance and not stance:
            self.lift_off_s = t_s
        if stance and not self.stance:
            self.pitch_reference_rad = est.body_pitch_rad     # reference model starts here
        self.stance = stance
        if stance:
            self.leg_demand_m += self.leg_velocity_demand_m_s * self.dt_s          # eq 5-39
            self.leg_demand_m = min(self.leg_demand_m,
                                    est.average_position_m + self.leg_overload_margin_m)
            self.pitch_reference_rad -= self.attitude_rate_per_s * self.dt_s * (
                self.pitch_reference_rad - self.pitch_demand_rad)                  # eq 5-46
            # eq 5-46 as a hip rate demand: follow the body's rotation (the overdamped K_b2
            # term) and turn it towards the reference at attitude_bandwidth_rad_s
            pitch_step = est.body_pitch_rad - self._last_pitch_rad
            self.hip_angle_demand_rad += self.attitude_rate_gain * pitch_step + \
                self._attitude_blend * (
                est.body_pitch_rad - self.pitch_reference_rad)
        else:
            self.leg_demand_m *= self._leg_return          # back to mid-length in flight
            target = phi + (self.leg_angle_demand_rad - est.virtual_leg_angle_rad) / dtheta_dphi
            self.hip_angle_demand_rad += self._leg_angle_blend * (
                target - self.hip_angle_demand_rad)                                # eq 5-45
        self._last_pitch_rad = est.body_pitch_rad
        self.hip_demand_m = self.crank.length_m(self.hip_angle_demand_rad) - self.crank.l_mid
        lim = self.loop_travel_m
        if abs(self.hip_demand_m) > lim:
            self.hip_demand_m = math.copysign(lim, self.hip_demand_m)
            self.hip_angle_demand_rad = self.crank.thigh_angle_rad(self.hip_demand_m)
        self.leg_demand_m = max(-lim, min(lim, self.leg_demand_m))
        self.loop.hip_demand_m = self.hip_demand_m
        self.last_demand_m = self.leg_demand_m
        return self.loop.update(self.leg_demand_m, 0.0, state.piston_position_m, t_s)

    loop_travel_m = 0.035           # demands kept inside the 39 mm travel (Table 3.3)

    def initialise_from(self, last_drive, state, t_s: float) -> None:
        """Demands at the measured positions, integrals set for ``last_drive``.

        Nearly bumpless: the first update already moves the demands by one
        period of their laws (a flight return of dt/tau, a 1/35-period step of
        the leg angle servo), so its drive differs from ``last_drive`` by that.
        """
        est = state.hopper
        self.stance = bool(np.any(est.stance)) if est is not None else False
        y = np.asarray(state.piston_position_m, dtype=float)
        self.leg_demand_m = float(self.loop.modal_positions(y)[0])
        self.hip_demand_m = float(y[self.loop.hip])
        self.hip_angle_demand_rad = self.crank.thigh_angle_rad(self.hip_demand_m)
        if est is not None:
            self._last_pitch_rad = est.body_pitch_rad
            self.pitch_reference_rad = est.body_pitch_rad
        self.loop.hip_demand_m = self.hip_demand_m
        self.loop.initialise(last_drive, self.leg_demand_m, 0.0, y, t_s)
