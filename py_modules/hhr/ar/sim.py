"""A person walking with a marker-tracked AR headset: the data the alignment needs.

Plain functions and one seeded class, used by ``hhr-sim-headset``, the tests
and ``make bench-align``. The truth is drawn from the seed:

* the optical centre is the person's head, ``hhr.sim.person.HeadWalk``: a
  smooth closed path over the arena (0.5-1 m/s), head height 1.65 m with a
  gait bob, and the head yaws, pitches and rolls (several incommensurate
  frequencies, so every axis is excited, as the marker offset needs);
* ``T_mw_hw``: the headset's world is gravity-aligned to a few mrad, at a
  random yaw, with its origin where the walk starts (as a HoloLens does);
* ``T_marker_opt``: the optical centre 6-12 cm from the marker origin in a
  random direction, the marker frame at a random orientation (mocap software
  assigns it arbitrarily);
* mocap (``P_r`` = ``T_mw_marker``) at ``mocap_hz`` with white noise, stamped
  with the capture time, reaching the bus ``mocap_latency_s`` later;
* headset VO (``P_h`` = ``T_hw_opt``) at ``vo_hz`` with white noise, optional
  outlier glitches and a slow linear drift of its world (``D(t)``), stamped on
  the headset's clock ``time_offset_s`` ahead of the bus clock.

With drift the true world offset changes with time:
``T_mw_hw(t) = T_mw_hw(0) D(t)^-1`` where ``P_h = D(t) T_hw_mw(0) T_mw_opt``.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from hhr.ar.align import PoseSeries, inv_T, make_T
from hhr.sim.person import HeadWalk


@dataclasses.dataclass
class WalkParams:
    """Simulation parameters (the ``[sim]`` section of config/alignment.toml)."""
    mocap_hz: float = 100.0
    vo_hz: float = 60.0
    mocap_pos_noise_m: float = 0.0002      # 0.2 mm per axis, 1 sigma (the mocap)
    mocap_rot_noise_rad: float = 0.001     # 1 mrad per axis
    vo_pos_noise_m: float = 0.0005         # headset odometry jitter per frame, per axis
    vo_rot_noise_rad: float = 0.001
    vo_drift_m_per_min: float = 1.0e-3     # slow drift of the headset world (1 mm/min)
    vo_drift_rad_per_min: float = 0.5e-3   # and 0.5 mrad/min about its origin
    vo_outlier_rate: float = 0.0           # fraction of VO frames with a glitch
    vo_outlier_m: float = 0.03             # glitch size, m and rad
    vo_outlier_rad: float = 0.03
    time_offset_s: float = 0.020           # headset stamp minus bus time for the same instant
    mocap_latency_s: float = 0.013         # capture -> bus (the architecture's ~13 ms)
    vo_latency_s: float = 0.030            # headset pose -> bus
    arena_m: float = 1.5                   # half-size of the walked area
    walk_mps: float = 0.8                  # typical walking speed

    def validate(self):
        for name in ("mocap_hz", "vo_hz", "arena_m", "walk_mps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("mocap_pos_noise_m", "mocap_rot_noise_rad", "vo_pos_noise_m", "vo_rot_noise_rad",
                     "mocap_latency_s", "vo_latency_s", "vo_outlier_m", "vo_outlier_rad"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.vo_outlier_rate <= 1:
            raise ValueError(f"vo_outlier_rate must be in [0, 1], got {self.vo_outlier_rate}")


class HeadsetWalk:
    """One seeded walk: the true trajectory, transforms, and noisy measurements."""

    def __init__(self, seed: int = 0, params: WalkParams | None = None):
        self.p = params or WalkParams()
        self.rng = np.random.default_rng(seed)
        r = np.random.default_rng([seed, 7])             # truth draws, independent of the noise stream
        self.head = HeadWalk(r, self.p.arena_m, self.p.walk_mps)   # the person's head: the first truth draws
        R_mo = Rotation.random(random_state=r)
        self.T_marker_opt = make_T(R_mo, self._unit(r) * r.uniform(0.06, 0.12))
        T0 = self.T_mw_opt(np.array([0.0]))[0]
        yaw = r.uniform(-np.pi, np.pi)
        tilt = r.normal(scale=0.003, size=2)
        self.T_mw_hw0 = make_T(Rotation.from_euler("ZYX", [yaw, tilt[0], tilt[1]]), T0[:3, 3])
        self._drift_v = self._unit(r) * self.p.vo_drift_m_per_min / 60.0
        self._drift_w = self._unit(r) * self.p.vo_drift_rad_per_min / 60.0

    @staticmethod
    def _unit(r) -> np.ndarray:
        v = r.normal(size=3)
        return v / np.linalg.norm(v)

    # ---- truth
    def optical(self, t) -> tuple[np.ndarray, Rotation]:
        """True optical-centre pose in the mocap world at times t (s): (pos (N,3), Rotation)."""
        pos, ypr = self.head.pose(t)
        return pos, Rotation.from_euler("ZYX", ypr)

    def T_mw_opt(self, t) -> np.ndarray:
        pos, R = self.optical(t)
        T = np.tile(np.eye(4), (len(pos), 1, 1))
        T[:, :3, :3] = R.as_matrix()
        T[:, :3, 3] = pos
        return T

    def drift(self, t: float) -> np.ndarray:
        """D(t): the headset world's drift (in headset-world coordinates) at time t."""
        return make_T(Rotation.from_rotvec(self._drift_w * t), self._drift_v * t)

    def T_mw_hw(self, t: float) -> np.ndarray:
        """The true world offset at time t (bus clock, s), drift included."""
        return self.T_mw_hw0 @ inv_T(self.drift(t))

    # ---- measurements
    def mocap(self, t) -> PoseSeries:
        """Marker poses captured at bus times t (s), with noise."""
        t = np.asarray(t, float)
        pos, R = self.optical(t)
        R_mo = Rotation.from_matrix(self.T_marker_opt[:3, :3])
        R_mk = R * R_mo.inv()                            # T_mw_marker = T_mw_opt T_marker_opt^-1
        p_mk = pos - R_mk.apply(self.T_marker_opt[:3, 3])
        p_mk = p_mk + self.rng.normal(scale=self.p.mocap_pos_noise_m, size=p_mk.shape)
        R_mk = R_mk * Rotation.from_rotvec(self.rng.normal(scale=self.p.mocap_rot_noise_rad, size=p_mk.shape))
        return PoseSeries(t, p_mk, _quat(R_mk))

    def vo(self, t) -> PoseSeries:
        """Headset poses at true bus times t (s), stamped on the headset's clock, with noise and drift."""
        t = np.asarray(t, float)
        pos, R = self.optical(t)
        R_hw = Rotation.from_matrix(self.T_mw_hw0[:3, :3]).inv()
        p_hw = -R_hw.apply(self.T_mw_hw0[:3, 3])
        R_d = Rotation.from_rotvec(np.outer(t, self._drift_w))
        p_d = np.outer(t, self._drift_v)
        R_h = R_d * R_hw * R                              # D(t) T_hw_mw T_mw_opt
        p_h = R_d.apply(R_hw.apply(pos) + p_hw) + p_d
        n = len(t)
        p_h = p_h + self.rng.normal(scale=self.p.vo_pos_noise_m, size=(n, 3))
        rv = self.rng.normal(scale=self.p.vo_rot_noise_rad, size=(n, 3))
        out = self.rng.random(n) < self.p.vo_outlier_rate
        if np.any(out):
            k = int(out.sum())
            p_h[out] += np.array([self._unit(self.rng) for _ in range(k)]) * self.p.vo_outlier_m
            rv[out] += np.array([self._unit(self.rng) for _ in range(k)]) * self.p.vo_outlier_rad
        R_h = R_h * Rotation.from_rotvec(rv)
        return PoseSeries(t + self.p.time_offset_s, p_h, _quat(R_h))

    def mocap_times(self, t0: float, t1: float) -> np.ndarray:
        dt = 1.0 / self.p.mocap_hz
        k0 = int(np.ceil(t0 / dt - 1e-9))
        return np.arange(k0, int(np.ceil(t1 / dt - 1e-9))) * dt

    def vo_times(self, t0: float, t1: float) -> np.ndarray:
        dt = 1.0 / self.p.vo_hz
        phase = 0.37 * dt                                 # the two clocks do not tick together
        k0 = int(np.ceil((t0 - phase) / dt - 1e-9))
        return phase + np.arange(k0, int(np.ceil((t1 - phase) / dt - 1e-9))) * dt


def _quat(R: Rotation) -> np.ndarray:
    q = R.as_quat(scalar_first=True)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


@dataclasses.dataclass
class Recording:
    walk: HeadsetWalk
    mocap: PoseSeries        # bus-clock capture times
    vo: PoseSeries           # headset-clock stamps

    def truth_world(self, t_bus: float) -> np.ndarray:
        return self.walk.T_mw_hw(t_bus)


def simulate(duration_s: float, seed: int = 0, params: WalkParams | None = None,
             t0_s: float = 0.0) -> Recording:
    """A whole walk of ``duration_s`` seconds starting at bus time ``t0_s``."""
    walk = HeadsetWalk(seed, params)
    mc = walk.mocap(walk.mocap_times(t0_s, t0_s + duration_s))
    vo = walk.vo(walk.vo_times(t0_s, t0_s + duration_s))
    return Recording(walk, mc, vo)
