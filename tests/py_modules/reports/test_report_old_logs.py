"""The drawing report reads a log's messages by the type they stand for today (hhr.msgs.SUCCESSOR):
an old log's deprecated types (no seq) are read as their successors; any other type on a channel is
refused, naming the channel. The log is written by liblcm's own writer."""
from __future__ import annotations

import lcm
import pytest

from hhr import msgs
from hhr.reports.drawing import _read


def _state(cls, utime):
    m = cls()
    m.utime, m.pos, m.quat = utime, [0.1, 0.2, 0.3], [1.0, 0.0, 0.0, 0.0]
    return m


def _write(path, events):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for k, (ch, m) in enumerate(events):
        log.write_event(1_000_000 + k, ch, m.encode())
    log.close()


def test_an_old_logs_deprecated_types_read_as_their_successors(tmp_path):
    p = tmp_path / "old.lcm"
    _write(p, [("STATE_ROBOT", _state(msgs.state_t, 10)), ("STATE_ROBOT", _state(msgs.state2_t, 20)),
               ("TRUTH_ROBOT", _state(msgs.state_t, 10))])
    got = _read(p)
    assert [type(m).__name__ for m in got["STATE_ROBOT"]] == ["state_t", "state2_t"]
    assert [m.utime for m in got["TRUTH_ROBOT"]] == [10]


@pytest.mark.parametrize("cls", [msgs.ee_target_t, msgs.ee_target2_t, msgs.joint_cmd2_t])
def test_another_type_on_a_channel_is_refused_by_name(tmp_path, cls):
    p = tmp_path / "bad.lcm"
    m = cls()
    m.utime = 5
    _write(p, [("STATE_ROBOT", m)])
    with pytest.raises(msgs.DecodeError, match=f"STATE_ROBOT: {cls.__name__}, expected state2_t"):
        _read(p)
