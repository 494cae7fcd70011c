"""Stance/flight detection without a contact sensor, and hop events.

The robots have no foot switch (§5.2: the self-excited controller needs none,
and neither does this estimator).  The phase of each leg is read from its
spring displacement l_s: the extension spring of BBH2 can only extend when the
foot carries load, and in flight it sits at its natural length (l_s ≈ 0 up
to encoder quantisation, 0.045°/count × l_EF ≈ 0.06 mm).

Phase decision (Schmitt trigger): flight → stance when l_s rises above
``on_threshold_m``; stance → flight when it falls below ``off_threshold_m``
(< on).  A phase must also have lasted ``min_phase_s`` before it can end,
which rejects impact chatter.  The decision lags the physical event, so the
event *time* is re-estimated from the recent samples: a straight line is
fitted to the samples of the edge inside the band [off, on] and extrapolated
to l_s = 0 (touchdown: first instant the spring is loaded; lift-off: the
instant it returns to its natural length).  With fewer than two band samples
the crossing of the off level is interpolated instead.

Hop figures (§5.3.2): stance duration T_s = t_LO − t_TD; flight time
T_f = t_TD − t_LO(previous); apex height from a ballistic flight,
h = g T_f² / 8, which is the CoG apex above the mean of its lift-off and
touchdown heights (equal in steady hopping); forward velocity at touchdown from the foot
position relative to the body CoG (world frame) while the foot is planted:
v = −d(x_foot − x_CoG)/dt, a least-squares slope over the first
``velocity_window_s`` of stance, counted from the back-dated touchdown (the
samples since then are kept, so a late decision does not shift the window).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class HopEvent:
    """One touchdown or lift-off of one leg.  Times [s], heights [m], velocities [m/s].

    Touchdown: ``flight_time_s`` and ``apex_height_m`` (NaN before the first
    lift-off).  Lift-off: ``touchdown_time_s``, ``stance_duration_s`` and
    ``touchdown_velocity_m_s`` (NaN if the stance was shorter than the
    velocity window).  ``detected_time_s`` is the sample at which the phase
    change was decided.
    """

    kind: str                       # 'touchdown' | 'lift_off'
    leg: int
    time_s: float
    detected_time_s: float
    flight_time_s: float = math.nan
    apex_height_m: float = math.nan
    touchdown_time_s: float = math.nan
    stance_duration_s: float = math.nan
    touchdown_velocity_m_s: float = math.nan


def _line_fit(ts, ys):
    """Least-squares y = a + b t; returns (a, b) or None when degenerate."""
    n = len(ts)
    if n < 2:
        return None
    tm = sum(ts) / n
    ym = sum(ys) / n
    stt = sum((t - tm) ** 2 for t in ts)
    if stt <= 0.0:
        return None
    b = sum((t - tm) * (y - ym) for t, y in zip(ts, ys)) / stt
    return ym - b * tm, b


class LegPhaseDetector:
    """Stance/flight of one leg from its spring displacement, with hop events."""

    def __init__(self, leg: int, on_threshold_m: float, off_threshold_m: float,
                 min_phase_s: float, velocity_window_s: float, gravity_m_s2: float,
                 history_s: float = 0.1):
        if not 0.0 < off_threshold_m < on_threshold_m:
            raise ValueError(f'need 0 < off_threshold_m ({off_threshold_m}) < '
                             f'on_threshold_m ({on_threshold_m})')
        self.leg = leg
        self.on_m = on_threshold_m
        self.off_m = off_threshold_m
        self.min_phase_s = min_phase_s
        self.velocity_window_s = velocity_window_s
        self.g = gravity_m_s2
        self.history_s = history_s
        self.reset()

    def reset(self) -> None:
        self.stance = False
        self._phase_start_s = -math.inf
        self._hist: deque = deque()
        self._foot_hist: deque = deque()        # (t, foot_x_rel) of the last history_s
        self.last_touchdown_s = math.nan
        self.last_lift_off_s = math.nan
        self.last_touchdown_velocity_m_s = math.nan
        self.last_apex_height_m = math.nan
        self.last_stance_duration_s = math.nan
        self.last_flight_time_s = math.nan
        self.hops = 0
        self._vel_t: list = []
        self._vel_x: list = []
        self._velocity_done = True

    def _edge_time(self, rising: bool) -> float:
        """Event time from the samples of the current edge (see module docstring)."""
        h = self._hist
        now = h[-1][0]
        band_t, band_y = [], []
        crossing = None
        below = None                     # the last sample before the band (rising edge)
        for i in range(len(h) - 2, -1, -1):
            t, y = h[i]
            if self.off_m <= y <= self.on_m:
                band_t.append(t)
                band_y.append(y)
                continue
            below = (t, y)
            break
        if rising and below is not None and band_t:
            (t0, y0), (t1, y1) = below, (band_t[-1], band_y[-1])
        elif rising and below is not None:
            (t0, y0), (t1, y1) = below, h[-1]
        elif not rising and band_t:
            (t0, y0), (t1, y1) = (band_t[0], band_y[0]), h[-1]
        elif not rising and len(h) >= 2:
            (t0, y0), (t1, y1) = h[-2], h[-1]          # fell through the band in one period
        else:
            t0 = None
        if t0 is not None and y1 != y0:
            crossing = t0 + (self.off_m - y0) * (t1 - t0) / (y1 - y0)
        fit = _line_fit(band_t, band_y)
        if fit is not None and ((fit[1] > 0.0) if rising else (fit[1] < 0.0)):
            ref = crossing if crossing is not None else now
            return min(max(-fit[0] / fit[1], ref - self.history_s), ref + self.history_s)
        return crossing if crossing is not None else now

    def update(self, t_s: float, spring_displacement_m: float,
               foot_x_rel_m: float = math.nan) -> HopEvent | None:
        """Feed one sample; returns the event decided at this sample, if any.

        ``foot_x_rel_m``: horizontal foot position relative to the body CoG in
        the world frame [m] (NaN when unknown).
        """
        h = self._hist
        h.append((t_s, spring_displacement_m))
        while h and h[0][0] < t_s - self.history_s:
            h.popleft()
        fh = self._foot_hist
        if math.isfinite(foot_x_rel_m):
            fh.append((t_s, foot_x_rel_m))
            while fh and fh[0][0] < t_s - self.history_s:
                fh.popleft()
        event = None
        dwell_ok = t_s - self._phase_start_s >= self.min_phase_s
        if not self.stance and spring_displacement_m > self.on_m and dwell_ok:
            t_ev = self._edge_time(rising=True)
            flight = t_ev - self.last_lift_off_s if math.isfinite(self.last_lift_off_s) \
                else math.nan
            apex = self.g * flight * flight / 8.0 if math.isfinite(flight) else math.nan
            self.stance = True
            self._phase_start_s = t_s
            self.last_touchdown_s = t_ev
            self.last_flight_time_s = flight
            self.last_apex_height_m = apex
            # the velocity fit starts at the back-dated touchdown, not at the decision
            window = [(t, x) for t, x in fh
                      if t_ev - 1e-9 <= t <= t_ev + self.velocity_window_s]
            self._vel_t = [t for t, _ in window]
            self._vel_x = [x for _, x in window]
            self._velocity_done = False
            self.last_touchdown_velocity_m_s = math.nan
            event = HopEvent('touchdown', self.leg, t_ev, t_s, flight_time_s=flight,
                             apex_height_m=apex)
        elif self.stance and spring_displacement_m < self.off_m and dwell_ok:
            t_ev = self._edge_time(rising=False)
            if not self._velocity_done and len(self._vel_t) >= 2 and \
                    self._vel_t[-1] - self._vel_t[0] >= 0.5 * self.velocity_window_s:
                self._finish_velocity()
            self.stance = False
            self._phase_start_s = t_s
            stance_s = t_ev - self.last_touchdown_s
            self.last_lift_off_s = t_ev
            self.last_stance_duration_s = stance_s
            self.hops += 1
            event = HopEvent('lift_off', self.leg, t_ev, t_s,
                             touchdown_time_s=self.last_touchdown_s,
                             stance_duration_s=stance_s,
                             touchdown_velocity_m_s=self.last_touchdown_velocity_m_s)
        elif self.stance and not self._velocity_done and math.isfinite(foot_x_rel_m):
            if t_s - self.last_touchdown_s <= self.velocity_window_s:
                self._vel_t.append(t_s)
                self._vel_x.append(foot_x_rel_m)
            elif len(self._vel_t) >= 2:
                self._finish_velocity()
        return event

    def _finish_velocity(self) -> None:
        fit = _line_fit(self._vel_t, self._vel_x)
        self.last_touchdown_velocity_m_s = -fit[1] if fit is not None else math.nan
        self._velocity_done = True
