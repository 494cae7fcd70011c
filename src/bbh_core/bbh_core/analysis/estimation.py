"""Validation of the hopper estimator against a plant's ground truth (issue 4 targets).

Runs a plant that follows the PLANT_API contract (``snapshot()`` with
``spring_extension_m``, ``heel_angle_rad``, ``in_contact``, ``body_pose``,
``body_velocity``; ``step_period(volts)``) in closed loop with a bbh
controller fed by the estimator, and scores the estimate:

* l_s RMS error (target < 0.3 mm);
* touchdown / lift-off timing against the plant's contact flags (target
  within 5 ms), missed and false events (target none);
* each lift-off also against the instant the true spring returns to its
  natural length, and the true l_s at the flagged lift-off.  A foot that
  leaves the ground with its spring loaded springs back freely (BBH2 planar
  landing at 0.24 m/s: 7 mm, 5.9 ms on the full model); the estimator,
  which sees only l_s, dates that return, not the flag;
* apex height g T_f²/8 against the body's apex above the mean of its
  lift-off and touchdown heights (target within 10 %);
* forward velocity at touchdown against ``body_velocity[0]`` (target within
  0.03 m/s on the planar rig).  The estimate assumes a planted toe; on a
  frictionless ground (e.g. the ``vertical`` rig of config/bbh2.yaml, where
  the toe slides as the ankle drops) its error is the sliding speed, so
  score velocity on the planar rig only.

Sensor readings are quantised as the DAQ would deliver them: potentiometer
through the converter (``daq.converter_bits`` over ±``daq.converter_range_v``
at ``sensors.pot_volts_per_m``, Tables 3.6/3.10), heel encoder in counts of
``sensors.encoder_counts_per_rev`` (§3.1.3.2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..control.base import control_input_from_estimate

#: an estimated event further than this from every true one is false [s]
MATCH_WINDOW_S = 0.05
#: true contact or flight runs shorter than this are impact chatter, not phases [s]: the toe
#: bounces on the ground spring-damper (eqs 4-9/4-10) for 1-3 ms at touchdown
CONTACT_CHATTER_S = 0.005


def debounce_contact(in_contact: np.ndarray, n_periods: int) -> np.ndarray:
    """Ground-truth contact flags (n,) without runs shorter than ``n_periods``.

    Flight gaps shorter than that inside a contact are filled first (a bounce
    within a stance), then contacts shorter than that are removed (a bounce
    in flight).  Runs touching either end of the record are kept.
    """
    c = np.asarray(in_contact, dtype=bool).copy()
    for value in (False, True):
        i, n = 0, len(c)
        while i < n:
            if c[i] != value:
                i += 1
                continue
            j = i
            while j < n and c[j] == value:
                j += 1
            if i > 0 and j < n and j - i < n_periods:
                c[i:j] = not value
            i = j
    return c


@dataclass
class EstimatorScore:
    """Errors of one run; arrays hold one entry per matched event or hop."""

    spring_rms_error_m: float
    spring_max_error_m: float
    touchdown_errors_s: np.ndarray
    lift_off_errors_s: np.ndarray
    missed_events: int
    false_events: int
    apex_relative_errors: np.ndarray
    touchdown_velocity_errors_m_s: np.ndarray
    #: per entry of ``lift_off_errors_s``: estimate minus the true spring's return to l_s <= 0
    #: after the flagged lift-off [s], and the true l_s at the flagged lift-off [m]
    lift_off_return_errors_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lift_off_spring_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def meets_targets(self) -> dict[str, bool]:
        """Each validation target of issue 4 (empty error lists count as met)."""
        mx = lambda a: float(np.max(np.abs(a))) if len(a) else 0.0  # noqa: E731
        return {'spring_rms_below_0.3mm': self.spring_rms_error_m < 0.3e-3,
                'events_within_5ms': max(mx(self.touchdown_errors_s),
                                         mx(self.lift_off_errors_s)) <= 5e-3,
                'lift_offs_within_5ms_of_spring_return':
                    mx(self.lift_off_return_errors_s) <= 5e-3,
                'no_false_or_missed_events': self.false_events == 0 and
                self.missed_events == 0,
                'apex_within_10pct': mx(self.apex_relative_errors) <= 0.10,
                'velocity_within_0.03': mx(self.touchdown_velocity_errors_m_s) <= 0.03}


def _match(true_t: np.ndarray, est_t: np.ndarray):
    """Nearest-neighbour matching within MATCH_WINDOW_S: (errors, missed, false, pairs).

    ``pairs``: (index into true_t, index into est_t) of each error, in order.
    """
    errors, used, pairs = [], set(), []
    for i, t in enumerate(true_t):
        if len(est_t) == 0:
            break
        j = int(np.argmin(np.abs(est_t - t)))
        if abs(est_t[j] - t) <= MATCH_WINDOW_S and j not in used:
            used.add(j)
            errors.append(est_t[j] - t)
            pairs.append((i, j))
    return np.array(errors), len(true_t) - len(errors), len(est_t) - len(used), pairs


def spring_return_time(time_s: np.ndarray, spring_m: np.ndarray, after_s: float) -> float:
    """First instant at or after ``after_s`` [s] at which ``spring_m`` (n,) [m] is <= 0.

    Linear interpolation between samples of ``time_s`` (n,) [s]; NaN if it never returns.
    """
    i = int(np.searchsorted(time_s, after_s))
    back = np.nonzero(spring_m[i:] <= 0.0)[0]
    if not len(back):
        return math.nan
    j = i + int(back[0])
    if j == 0 or j == i:
        return float(time_s[j])
    y0, y1 = float(spring_m[j - 1]), float(spring_m[j])
    return float(time_s[j - 1] + y0 * (time_s[j] - time_s[j - 1]) / (y0 - y1))


def run_and_score(plant, robot, estimator, controller, duration_s: float,
                  settle_s: float = 0.0) -> tuple[EstimatorScore, dict]:
    """Close the loop plant → sensors → estimator → controller for ``duration_s`` [s].

    Events and errors before ``settle_s`` are ignored.  Returns the score and
    the per-period log (``time_s``, ``spring_true_m``, ``spring_est_m``,
    ``in_contact``, ``stance``, ``body_height_m``, ``body_vx_m_s``, ``events``).
    """
    s, d = robot.sensors, robot.daq
    pot_lsb_m = 2.0 * d.converter_range_v / (1 << d.converter_bits) / s.pot_volts_per_m
    enc_rad = 2.0 * math.pi / s.encoder_counts_per_rev
    valve = robot.actuators[0].valve
    volts_per_drive = valve.rated_current_a / valve.motor_controller_gain_a_per_v
    n = int(round(duration_s / robot.control_period_s))
    log = {k: [] for k in ('time_s', 'spring_true_m', 'spring_est_m', 'in_contact', 'stance',
                           'body_height_m', 'body_vx_m_s')}
    events = []
    for _ in range(n):
        snap = plant.snapshot()
        t = plant.time_s
        y = np.round(np.asarray(snap.piston_position_m) / pot_lsb_m) * pot_lsb_m
        heel = None
        if snap.heel_angle_rad is not None:
            heel = np.round(np.asarray(snap.heel_angle_rad) / enc_rad) * enc_rad
        pitch = float(snap.body_pose[2]) if snap.body_pose is not None else 0.0
        est = estimator.update(t, y, snap.piston_pressure_pa, heel, pitch)
        drive = controller.update(control_input_from_estimate(est), t)
        log['time_s'].append(t)
        log['spring_true_m'].append(np.array(snap.spring_extension_m, dtype=float))
        log['spring_est_m'].append(est.spring_displacement_m)
        log['in_contact'].append(np.array(snap.in_contact, dtype=bool))
        log['stance'].append(est.stance)
        log['body_height_m'].append(float(snap.body_pose[1]))
        log['body_vx_m_s'].append(float(snap.body_velocity[0]))
        events.extend(est.events)
        plant.step_period(np.clip(drive, -1.0, 1.0) * volts_per_drive)
    arr = {k: np.array(v) for k, v in log.items()}
    arr['events'] = events
    return score_log(arr, events, settle_s), arr


def score_log(arr: dict, events, settle_s: float) -> EstimatorScore:
    """Score an estimator log against ground truth (a live run or a recording).

    ``arr``: ``time_s`` (n,), ``spring_est_m`` / ``spring_true_m`` (n, n_legs) [m],
    ``in_contact`` (n, n_legs) bool, ``body_height_m`` and ``body_vx_m_s`` (n,);
    ``events``: objects with the fields of ``bbh_msgs/HopEvent`` (``kind``,
    ``leg``, ``time_s``, ``apex_height_m``, ``touchdown_time_s``,
    ``touchdown_velocity_m_s``).  Events and errors before ``settle_s`` are ignored.
    The true contact flags are debounced first (:func:`debounce_contact`,
    ``CONTACT_CHATTER_S``).
    """
    t = arr['time_s']
    keep = t >= settle_s
    err = arr['spring_est_m'][keep] - arr['spring_true_m'][keep]
    td_e, lo_e, apex_e, vel_e, ret_e, lo_ls = [], [], [], [], [], []
    missed = false = 0
    yb, vx = arr['body_height_m'], arr['body_vx_m_s']
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    chatter = max(1, int(round(CONTACT_CHATTER_S / dt)))
    for leg in range(arr['in_contact'].shape[1]):
        c = debounce_contact(arr['in_contact'][:, leg], chatter).astype(int)
        edge = np.diff(c)
        td_true = t[1:][edge == 1]
        lo_true = t[1:][edge == -1]
        # events in the last MATCH_WINDOW_S may not be decidable yet: left out on both sides
        end = t[-1] - MATCH_WINDOW_S
        td_all, lo_all = td_true, lo_true
        td_true = td_true[(td_true >= settle_s) & (td_true <= end)]
        lo_true = lo_true[(lo_true >= settle_s) & (lo_true <= end)]
        evs = [e for e in events if e.leg == leg and settle_s <= e.time_s <= end]
        td_est = np.array([e.time_s for e in evs if e.kind == 'touchdown'])
        lo_est = np.array([e.time_s for e in evs if e.kind == 'lift_off'])
        ls_true = arr['spring_true_m'][:, leg]
        for true_t, est_t, sink in ((td_true, td_est, td_e), (lo_true, lo_est, lo_e)):
            e, m, f, pairs = _match(true_t, est_t)
            sink.extend(e.tolist())
            missed += m
            false += f
            if sink is lo_e:
                for i, j in pairs:
                    ret_e.append(est_t[j] - spring_return_time(t, ls_true, true_t[i]))
                    lo_ls.append(float(np.interp(true_t[i], t, ls_true)))
        for e in evs:
            if e.kind == 'touchdown' and math.isfinite(e.apex_height_m):
                before = lo_all[lo_all < e.time_s + MATCH_WINDOW_S]
                near_td = td_all[np.abs(td_all - e.time_s) <= MATCH_WINDOW_S]
                if len(before) == 0 or len(near_td) == 0:
                    continue
                t_lo, t_td = before.max(), near_td[0]
                if t_lo >= t_td:
                    continue
                m = (t >= t_lo) & (t <= t_td)
                h_lo, h_td = np.interp(t_lo, t, yb), np.interp(t_td, t, yb)
                h_true = yb[m].max() - 0.5 * (h_lo + h_td)
                if h_true > 1e-3:                 # below 1 mm the ratio is meaningless
                    apex_e.append(e.apex_height_m / h_true - 1.0)
            if e.kind == 'lift_off' and math.isfinite(e.touchdown_velocity_m_s):
                near_td = td_all[np.abs(td_all - e.touchdown_time_s) <= MATCH_WINDOW_S]
                if len(near_td):
                    vel_e.append(e.touchdown_velocity_m_s - float(np.interp(near_td[0], t, vx)))
    return EstimatorScore(float(np.sqrt(np.mean(err ** 2))) if err.size else math.nan,
                          float(np.max(np.abs(err))) if err.size else math.nan,
                          np.array(td_e), np.array(lo_e), missed, false, np.array(apex_e),
                          np.array(vel_e), np.array(ret_e), np.array(lo_ls))
