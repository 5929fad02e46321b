"""hhr-sim-headset: a person walking with a marker-tracked AR headset, on the bus.

Publishes MOCAP_HEADSET (the headset marker in the mocap world, 100 Hz, with
capture and arrival times) and HEADSET_VO (the optical centre in the
headset's own drifting world, 60 Hz, stamped on the headset's clock), both
hhr.rigid_body_t, in order of arrival; the truth on TRUTH_ALIGNMENT
(hhr.alignment2_t: the current world offset, the marker offset, the clock
offset); RIG_STATUS once a second of bus time. Seeded: the same seed and
config publish the same messages. The walk itself is ``hhr.ar.sim``.
As a driver it paces itself by the wall clock, ``--speed`` times real time.
"""
from __future__ import annotations

import heapq
import sys
import time

import numpy as np

from hhr import config
from hhr.ar.align import STATUS_ALIGNED
from hhr.rotation import matrix_to_pose
from hhr.ar.settings import DEFAULT_CONFIG, AlignmentConfig, SimSection
from hhr.ar.sim import HeadsetWalk
from hhr import process

CHUNK_S = 0.5   # simulated ahead in blocks of this much bus time (vectorised, then paced out)


def messages(cfg: SimSection, walk: HeadsetWalk, t0: float, t1: float, jitter_rng):
    """(arrival bus time s, channel, message) for every message captured in [t0, t1), unsorted."""
    from hhr.msgs import alignment2_t, rigid_body_t
    base = cfg.start_utime
    out = []
    for channel, series, lat, stamp_shift in (
            (cfg.mocap_channel, walk.mocap(walk.mocap_times(t0, t1)), cfg.mocap_latency_s, 0.0),
            (cfg.vo_channel, walk.vo(walk.vo_times(t0, t1)), cfg.vo_latency_s, cfg.time_offset_s)):
        arrive = series.t_s - stamp_shift + lat + np.abs(jitter_rng.normal(scale=cfg.latency_jitter_s,
                                                                          size=len(series)))
        frame0 = int(round(t0 * (cfg.mocap_hz if channel == cfg.mocap_channel else cfg.vo_hz)))
        for k in range(len(series)):
            m = rigid_body_t()
            m.utime = base + int(round(series.t_s[k] * 1e6))
            m.utime_recv = base + int(round(arrive[k] * 1e6))
            m.body = cfg.body
            m.pos = [float(v) for v in series.pos[k]]
            m.quat = [float(v) for v in series.quat[k]]
            m.tracked = True
            m.residual_m = cfg.mocap_pos_noise_m if channel == cfg.mocap_channel else 0.0
            m.frame = frame0 + k
            out.append((float(arrive[k]), channel, m))
    dt = 1.0 / cfg.truth_hz
    for t in np.arange(np.ceil(t0 / dt - 1e-9), np.ceil(t1 / dt - 1e-9)) * dt:
        m = alignment2_t()
        m.utime = base + int(round(t * 1e6))
        m.pos, m.quat = (list(map(float, v)) for v in matrix_to_pose(walk.T_mw_hw(t)))
        m.marker_pos, m.marker_quat = (list(map(float, v)) for v in matrix_to_pose(walk.T_marker_opt))
        m.time_offset_s = cfg.time_offset_s
        m.status = STATUS_ALIGNED
        out.append((float(t), cfg.truth_channel, m))
    return out


def main(argv: list[str] | None = None, bus=None) -> int:
    ap = process.parser("hhr-sim-headset", __doc__, config_default=str(DEFAULT_CONFIG), set_example="sim.seed=3")
    ap.add_argument("--speed", type=float, help="times real time (overrides sim.speed)")
    ap.add_argument("--duration", type=float, help="seconds of walk, 0 = until stopped (overrides sim.duration_s)")
    ap.add_argument("--seed", type=int, help="overrides sim.seed")
    return process.main("hhr-sim-headset", ap, run, argv, bus)


def run(proc: process.Process, args) -> int:
    overrides = list(args.set)
    for key, val in (("speed", args.speed), ("duration_s", args.duration), ("seed", args.seed)):
        if val is not None:
            overrides.append(f"sim.{key}={val}")
    cfg = config.load(AlignmentConfig, args.config, overrides).sim
    bus = proc.open_bus(args.lcm_url)
    walk = HeadsetWalk(cfg.seed, cfg)
    jitter = np.random.default_rng([cfg.seed, 11])
    status = proc.status(bus, channel=cfg.status_channel)

    wall0 = time.monotonic()
    queue: list = []        # (arrival, seq, channel, msg); arrivals lag captures by < 1 chunk
    seq = 0
    t_gen = 0.0
    end = cfg.duration_s if cfg.duration_s > 0 else float("inf")
    while not proc.stopped:
        # messages captured from t_gen on arrive after t_gen: the head is safe to send once it is <= t_gen
        while t_gen < end and (not queue or queue[0][0] > t_gen):
            t1 = min(t_gen + CHUNK_S, end)
            for arrive, ch, m in messages(cfg, walk, t_gen, t1, jitter):
                heapq.heappush(queue, (arrive, seq, ch, m))
                seq += 1
            t_gen = t1
        if not queue:
            break
        arrive, _, ch, m = heapq.heappop(queue)
        wait = wall0 + arrive / cfg.speed - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        bus.publish(ch, m)
        status.count({cfg.mocap_channel: "mocap_out", cfg.vo_channel: "vo_out"}.get(ch, "truth_out"))
        status.maybe_publish(cfg.start_utime + int(arrive * 1e6))
    return 0


if __name__ == "__main__":
    sys.exit(main())
