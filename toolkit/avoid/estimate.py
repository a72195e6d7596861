"""Obstacle state estimation from observations: one alpha-beta filter per obstacle id.

An observation is a dict ``{"id", "t_s", "x_m", "y_m", "radius_m"}``: a measured centre at the
time it was taken (``t_s`` may lag the controller's time: the estimate is predicted to the
controller's time at constant velocity). A new id starts a track at the measured position;
its second observation sets the velocity by the backward difference; later ones correct the
constant-velocity prediction by ``alpha_m`` (position) and ``beta_m / dt`` (velocity) times
the residual. The gains fade as a track ages, ``alpha_m = max(alpha, 2 (2m - 1) / (m (m + 1)))``
and ``beta_m = max(beta, 6 / (m (m + 1)))`` for the ``m``-th measurement: the gains of the
least-squares straight-line fit through all ``m`` measurements (a growing-memory filter:
noise averages out over the track's age instead of a fixed few samples), floored at
``alpha``, ``beta`` so that it still follows an obstacle that turns. Missed samples need no
special case (``dt`` is the time since the last measurement); a track not observed for
``forget_s`` is dropped. With exact constant-velocity observations the residual is zero and
the estimate is exact from the second sample on, whatever the gains.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .types import Observation

__all__ = ["ObstacleTracker", "parse_observation"]


@dataclass
class _Track:
    t_s: float
    xy: np.ndarray
    v: np.ndarray
    radius_m: float
    n: int = 1
    res2: float = 0.0  # sum of squared residuals (m^2, both coordinates)
    n_res: int = 0


def parse_observation(o) -> tuple[object, float, np.ndarray, float]:
    """``(id, t_s, xy, radius_m)`` from an observation dict; a bad field is an InputError."""
    try:
        oid = o["id"]
        t = float(o["t_s"])
        xy = np.array([float(o["x_m"]), float(o["y_m"])])
        r = float(o["radius_m"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"observation: needs id, t_s, x_m, y_m, radius_m as numbers ({exc})") from None
    if not (math.isfinite(t) and np.all(np.isfinite(xy)) and math.isfinite(r) and r >= 0):
        raise InputError(f"observation {oid!r}: t_s, x_m, y_m, radius_m must be finite (radius >= 0)")
    return oid, t, xy, r


class ObstacleTracker:
    """Alpha-beta estimates of the observed obstacles (see the module docstring).

    ``alpha``, ``beta`` in (0, 1]; ``forget_s`` (s). :meth:`update` returns the estimate at
    the controller's time as an :class:`~toolkit.avoid.types.Observation` (ids in first-seen
    order)."""

    def __init__(self, alpha: float = 0.8, beta: float = 0.5, forget_s: float = 1.0):
        self.alpha, self.beta, self.forget_s = float(alpha), float(beta), float(forget_s)
        self.tracks: dict = {}
        #: per obstacle of the last :meth:`update`: the RMS residual per coordinate (m), an
        #: estimate of the measurement noise (0 with exact constant-velocity observations)
        self.noise_m = np.zeros(0)

    def _correct(self, tr: _Track, t: float, xy: np.ndarray, r: float) -> None:
        dt = t - tr.t_s
        if dt <= 1e-12:  # a repeated or out-of-order measurement: keep the newer state
            return
        if tr.n == 1:
            tr.v = (xy - tr.xy) / dt
            tr.xy = xy
        else:
            m = tr.n + 1
            alpha = max(self.alpha, 2.0 * (2 * m - 1) / (m * (m + 1)))
            beta = max(self.beta, 6.0 / (m * (m + 1)))
            pred = tr.xy + tr.v * dt
            res = xy - pred
            tr.res2 += float(res @ res)
            tr.n_res += 1
            tr.xy = pred + alpha * res
            tr.v = tr.v + (beta / dt) * res
        tr.t_s, tr.radius_m, tr.n = t, r, tr.n + 1

    def update(self, t_s: float, observations) -> Observation:
        """Fold in ``observations`` and return the estimate at ``t_s``."""
        for o in observations or ():
            oid, t, xy, r = parse_observation(o)
            tr = self.tracks.get(oid)
            if tr is None:
                self.tracks[oid] = _Track(t, xy, np.zeros(2), r)
            else:
                self._correct(tr, t, xy, r)
        for oid in [i for i, tr in self.tracks.items() if t_s - tr.t_s > self.forget_s + 1e-9]:
            del self.tracks[oid]
        ids = tuple(self.tracks)
        trs = [self.tracks[i] for i in ids]
        pos = np.array([tr.xy + tr.v * (t_s - tr.t_s) for tr in trs], dtype=float).reshape(-1, 2)
        vel = np.array([tr.v for tr in trs], dtype=float).reshape(-1, 2)
        radii = np.array([tr.radius_m for tr in trs], dtype=float)
        self.noise_m = np.array([math.sqrt(tr.res2 / (2 * tr.n_res)) if tr.n_res else 0.0 for tr in trs])
        return Observation(float(t_s), pos, vel, radii, ids)
