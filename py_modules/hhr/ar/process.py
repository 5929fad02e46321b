"""hhr-align: align the AR headset's world to the mocap world (thesis ch. 4.3.2).

Reads HEADSET_VO (the headset's pose in its own world) and MOCAP_HEADSET (its
marker in the mocap world), both hhr.rigid_body_t; collects pose pairs with
the 5 mm hold-off, calibrates both transforms and the clock offset once, then
keeps re-estimating the world offset through the thesis's smoothing filter
and publishes it on AR_ALIGNMENT (hhr.alignment2_t). RIG_STATUS once a second
of bus time. "Now" is the newest mocap capture time: the process replays a
log exactly and runs at any simulator speed.
"""
from __future__ import annotations

import math
import sys

from hhr import config
from hhr.ar.align import STATUS_ALIGNED, STATUS_CALIBRATING, OnlineAligner
from hhr.rotation import matrix_to_pose
from hhr.ar.settings import DEFAULT_CONFIG, AlignmentConfig, AlignSection
from hhr import process
from hhr.bus import Bus, StatusReporter


def check_pose(msg, channel: str) -> str | None:
    """Why a rigid_body_t cannot be used, or None."""
    if msg.utime <= 0:
        return f"{channel}: utime {msg.utime} is not a time"
    if not all(math.isfinite(v) for v in msg.pos):
        return f"{channel}: pos {list(msg.pos)} is not finite"
    if not all(math.isfinite(v) for v in msg.quat):
        return f"{channel}: quat {list(msg.quat)} is not finite"
    nq = math.sqrt(sum(v * v for v in msg.quat))
    if abs(nq - 1) > 1e-3:
        return f"{channel}: quat has norm {nq:.4g}, expected 1 (w, x, y, z)"
    return None


def alignment_msg(aligner: OnlineAligner, T_world, utime: int, status: int):
    from hhr.msgs import alignment2_t
    m = alignment2_t()
    m.utime = int(utime)
    m.status = status
    m.n_samples = aligner.calibration.n_samples if aligner.calibration else aligner.n_collected
    if T_world is not None:
        m.pos, m.quat = (list(map(float, v)) for v in matrix_to_pose(T_world))
    else:
        m.pos, m.quat = [0.0] * 3, [1.0, 0.0, 0.0, 0.0]
    if aligner.T_marker is not None:
        m.marker_pos, m.marker_quat = (list(map(float, v)) for v in matrix_to_pose(aligner.T_marker))
    else:
        m.marker_pos, m.marker_quat = [0.0] * 3, [1.0, 0.0, 0.0, 0.0]
    m.time_offset_s = float(aligner.time_offset_s)
    if aligner.calibration is not None:
        m.residual_pos_m = aligner.calibration.residual_pos_m
        m.residual_rot_rad = aligner.calibration.residual_rot_rad
    return m


class AlignProcess:
    """The LCM glue around ``OnlineAligner``."""

    def __init__(self, cfg: AlignSection, bus: Bus):
        from hhr.msgs import rigid_body_t
        self.cfg, self.bus = cfg, bus
        self.aligner = OnlineAligner(cfg.aligner_params())
        self.status = StatusReporter(bus, "hhr-align", channel=cfg.status_channel)
        self.now_us = 0
        self._next_pub_us = 0
        self._period_us = int(1e6 / cfg.publish_hz)
        bus.subscribe(cfg.vo_channel, rigid_body_t, self.on_vo)
        bus.subscribe(cfg.mocap_channel, rigid_body_t, self.on_mocap)

    def _bad(self, why: str):
        self.status.count("bad_pose")
        if self.status.counters["bad_pose"] == 1:
            print(f"hhr-align: {why} (counting further ones)", file=sys.stderr)
        self.status.message = why

    def on_mocap(self, msg):
        self.status.count("mocap_in")
        why = check_pose(msg, self.cfg.mocap_channel)
        if why:
            return self._bad(why)
        self.now_us = max(self.now_us, msg.utime)
        if not msg.tracked:
            self.status.count("mocap_untracked")
        else:
            self._handle(self.aligner.add_mocap(msg.utime * 1e-6, msg.pos, msg.quat))
        self._report()

    def on_vo(self, msg):
        self.status.count("vo_in")
        why = check_pose(msg, self.cfg.vo_channel)
        if why:
            return self._bad(why)
        if self.now_us == 0:
            self.now_us = msg.utime_recv
        if not msg.tracked:
            self.status.count("vo_untracked")
        else:
            self._handle(self.aligner.add_vo(msg.utime * 1e-6, msg.pos, msg.quat))
        self._report()

    def _handle(self, events):
        for kind, payload in events:
            if kind == "calibrated":
                c = payload
                self.status.message = (f"calibrated on {c.n_samples} pairs: residual "
                                       f"{c.residual_pos_m * 1e3:.2f} mm {c.residual_rot_rad * 1e3:.2f} mrad, "
                                       f"offset {c.time_offset_s * 1e3:.1f} ms")
                print(f"hhr-align: {self.status.message}", file=sys.stderr)
                self._publish(c.T_world, int((c.t_last_s - c.time_offset_s) * 1e6), force=True)
            elif kind == "failed":
                self.status.message = payload
                print(f"hhr-align: {payload}", file=sys.stderr)
            elif kind == "updated":
                t_bus_s, T_world = payload
                self._publish(T_world, int(round(t_bus_s * 1e6)))

    def _publish(self, T_world, utime: int, force: bool = False):
        if not force and utime < self._next_pub_us:
            return
        self._next_pub_us = utime + self._period_us
        self.bus.publish(self.cfg.out_channel, alignment_msg(self.aligner, T_world, utime, STATUS_ALIGNED))
        self.status.count("alignment_out")

    def _report(self):
        for k, v in self.aligner.counters.items():
            self.status.counters[k] = v
        if self.status.maybe_publish(self.now_us) and self.aligner.status != STATUS_ALIGNED:
            # progress while collecting, once a second
            self.bus.publish(self.cfg.out_channel,
                             alignment_msg(self.aligner, None, self.now_us, STATUS_CALIBRATING))


def build_parser(prog: str = "hhr-align"):
    return process.parser(prog, __doc__, config_default=str(DEFAULT_CONFIG), set_example="align.n_samples=300")


def main(argv: list[str] | None = None, bus: Bus | None = None) -> int:
    return process.main("hhr-align", build_parser(), run, argv, bus)


def run(proc: process.Process, args) -> int:
    cfg = config.load(AlignmentConfig, args.config, args.set).align
    bus = proc.open_bus(args.lcm_url)
    node = AlignProcess(cfg, bus)
    # a bug on one message must not take the rig's alignment down: counted, the loop goes on
    return proc.run(bus, node.status, timeout_s=0.2)


if __name__ == "__main__":
    sys.exit(main())
