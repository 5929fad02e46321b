"""hhr-joint-merge: config checks and the merge/hold rules, with a fake bus (the real bus: tests/integration)."""
from pathlib import Path

import pytest

from hhr import config as cfgmod
from hhr import msgs
from hhr.bridges.joint_merge import JointMerge, JointMergeConfig

REPO = Path(__file__).resolve().parents[3]


class FakeBus:
    def __init__(self):
        self.subs, self.out = {}, []
        # what hhr.bus.Bus keeps for the status reporter: malformed, sequence gaps, subscriptions
        self.bad, self.seq, self.subscriptions = {}, {}, {}

    def subscribe(self, ch, cls, handler):
        self.subs[ch] = handler

    def publish(self, ch, m):
        self.out.append((ch, m))


def js(utime, angles):
    m = msgs.joint_state2_t()
    m.utime, m.n, m.angle, m.vel = utime, len(angles), list(angles), [0.1] * len(angles)
    return m


def test_the_rig_config_loads_and_bad_ones_name_the_problem():
    cfg = cfgmod.load(JointMergeConfig, REPO / "config/robots/five_axis_joints.toml")
    assert [s.channel for s in cfg.sources] == ["JOINT_STATE_DELTA", "JOINT_STATE_WRIST"] and cfg.n == 5
    base = {"sources": [{"channel": "A", "joints": [0, 1, 2]}, {"channel": "B", "joints": [3, 4]}]}
    for change, msg in [({"sources": [{"channel": "A", "joints": [0, 1, 2, 3, 4]}]}, "at least two"),
                        ({"sources": [{"channel": "A", "joints": [0, 1, 2]}, {"channel": "B", "joints": [2, 3, 4]}]},
                         "joint 2 comes from two"),
                        ({"sources": [{"channel": "A", "joints": [0, 1]}, {"channel": "B", "joints": [3, 4]}]},
                         r"joints \[2\] come from no source"),
                        ({"output": "B"}, "also the output"),
                        ({"max_age_s": 0}, "max_age_s")]:
        with pytest.raises(cfgmod.ConfigError, match=msg):
            cfgmod.from_dict(JointMergeConfig, {**base, **change})


def test_each_clock_message_merges_the_latest_wrist_and_a_stale_or_bad_wrist_holds_it():
    cfg = cfgmod.load(JointMergeConfig, REPO / "config/robots/five_axis_joints.toml")
    bus = FakeBus()
    merge = JointMerge(cfg, bus)
    delta, wrist = bus.subs["JOINT_STATE_DELTA"], bus.subs["JOINT_STATE_WRIST"]
    delta(js(1_000_000, [0.1, 0.2, 0.3]))       # no wrist yet: held
    assert not [m for ch, m in bus.out if ch == "JOINT_STATE"]
    wrist(js(1_005_000, [0.4, -0.5]))
    delta(js(1_010_000, [0.1, 0.2, 0.3]))
    out = [m for ch, m in bus.out if ch == "JOINT_STATE"]
    assert len(out) == 1 and out[0].n == 5 and out[0].utime == 1_010_000
    assert list(out[0].angle) == [0.1, 0.2, 0.3, 0.4, -0.5]
    wrist(js(1_015_000, [float("nan"), 0.0]))   # rejected: the merge keeps the last good one
    wrist(js(1_015_000, [0.1, 0.2, 0.3]))       # wrong count: rejected
    delta(js(1_020_000, [0.1, 0.2, 0.3]))
    out = [m for ch, m in bus.out if ch == "JOINT_STATE"]
    assert list(out[-1].angle)[3:] == [0.4, -0.5]
    delta(js(1_060_000, [0.1, 0.2, 0.3]))       # the wrist is 55 ms old by the drives' clock: held
    assert len([m for ch, m in bus.out if ch == "JOINT_STATE"]) == 2
    c = merge.status.counters
    assert c["inputs_rejected"] == 2 and c["held_JOINT_STATE_WRIST"] == 2 and c["joint_state_out"] == 2
    assert "JOINT_STATE_WRIST: 55 ms old" in merge.status.message
