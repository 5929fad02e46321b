"""hhr.lcmlog, the one log reader, and ``hhr log info`` on damaged logs.

The logs are written by liblcm's own writer (lcm.EventLog), not by our
reader's helper, then cut or overwritten as a crash or a bad disk would.
"""
from __future__ import annotations

import json
import subprocess
import sys

import lcm
import pytest

from hhr import msgs
from hhr.lcmlog import LogError, LogReader

N = 400


def _imu(i):
    m = msgs.imu_t()
    m.utime, m.seq = 1_000_000 + i * 1000, i
    return m.encode()


def write_log(path, n=N):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for i in range(n):
        log.write_event(1_000_000 + i * 1000, "IMU" if i % 4 else "OTHER", _imu(i))
    log.close()
    return path


def offsets(path):
    """Byte offset of each event, from liblcm's reader (the reference)."""
    out = []
    log = lcm.EventLog(str(path), "r")
    pos = 0
    for ev in log:
        out.append(pos)
        pos += 28 + len(ev.channel) + len(ev.data)
    log.close()
    return out


def test_reads_what_liblcm_reads(tmp_path):
    p = write_log(tmp_path / "a.lcmlog")
    ref = [(ev.timestamp, ev.channel, ev.data) for ev in lcm.EventLog(str(p), "r")]
    with LogReader(p) as log:
        got = [(ev.timestamp, ev.channel, ev.data) for ev in log]
        assert log.problems == []
    assert got == ref
    with LogReader(p, channels={"OTHER"}) as log:
        assert [c for _, c, _ in log.iter_raw()] == ["OTHER"] * (N // 4)


def test_truncated_log_is_reported(tmp_path):
    p = write_log(tmp_path / "a.lcmlog")
    offs = offsets(p)
    cut = offs[N // 2] + 20          # half-way, inside an event's header
    p.write_bytes(p.read_bytes()[:cut])
    with LogReader(p) as log:
        evs = list(log)
        assert len(evs) == N // 2
        assert len(log.problems) == 1
        pr = log.problems[0]
        assert pr.kind == "truncated" and pr.offset == offs[N // 2] and pr.skipped == 20


def test_truncated_inside_data(tmp_path):
    p = write_log(tmp_path / "a.lcmlog")
    offs = offsets(p)
    cut = offs[N - 1] + 40
    p.write_bytes(p.read_bytes()[:cut])
    with LogReader(p) as log:
        assert len(list(log)) == N - 1
        assert [(x.kind, x.offset) for x in log.problems] == [("truncated", offs[N - 1])]


def test_garbage_in_the_middle_is_skipped_and_counted(tmp_path):
    p = write_log(tmp_path / "a.lcmlog")
    offs = offsets(p)
    raw = bytearray(p.read_bytes())
    start = offs[100] + 10            # 4 kB of garbage from inside event 100 on
    garbage = bytes((i * 37 + 11) % 251 for i in range(4096))
    raw[start:start + 4096] = garbage
    p.write_bytes(bytes(raw))
    first_after = next(i for i, o in enumerate(offs) if o >= start + 4096)
    with LogReader(p) as log:
        nums = [ev.number for ev in log]
        assert len(log.problems) == 1, log.problems
        pr = log.problems[0]
    assert pr.kind == "corrupt"
    assert pr.offset == offs[100]                  # event 100's header is whole; its body is not
    assert pr.offset + pr.skipped == offs[first_after]
    assert pr.lost_events == first_after - 100
    assert nums == list(range(100)) + list(range(first_after, N))


def test_not_a_log(tmp_path):
    p = tmp_path / "x.lcmlog"
    p.write_bytes(b"hello, this is not a log at all" * 10)
    with pytest.raises(LogError, match="not an LCM log"):
        LogReader(p)


def _info(*args):
    return subprocess.run([sys.executable, "-m", "hhr.cli", "log", "info", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_log_info_reports_truncation_and_strict_fails(tmp_path):
    p = write_log(tmp_path / "a.lcmlog")
    p.write_bytes(p.read_bytes()[:offsets(p)[N // 2] + 20])
    r = _info(p)
    assert r.returncode == 0, r.stderr
    assert "TRUNCATED" in r.stdout and f"byte {offsets(p)[-1] + 28 + 3 + len(_imu(0))}" in r.stdout
    r = _info(p, "--strict")
    assert r.returncode == 1
    r = _info(p, "--json")
    s = json.loads(r.stdout)
    assert s["problems"][0]["kind"] == "truncated" and s["total"] == N // 2


def test_log_info_summarises_past_garbage(tmp_path):
    p = write_log(tmp_path / "a.lcmlog")
    offs = offsets(p)
    raw = bytearray(p.read_bytes())
    raw[offs[100] + 10:offs[100] + 10 + 4096] = b"\xab" * 4096
    p.write_bytes(bytes(raw))
    s = json.loads(_info(p, "--json").stdout)
    assert s["problems"][0]["kind"] == "corrupt" and s["problems"][0]["offset"] == offs[100]
    assert s["total"] > 300         # the second half is summarised too
    r = _info(p)
    assert "CORRUPT" in r.stdout and "4" in r.stdout
    assert _info(p, "--strict").returncode == 1
    assert _info(write_log(tmp_path / "ok.lcmlog"), "--strict").returncode == 0


def test_an_event_with_garbage_in_its_payload_is_not_yielded(tmp_path):
    """The header is whole but the payload's end and what follows are garbage: the
    event must count as damaged, not pass as data."""
    p = write_log(tmp_path / "a.lcmlog")
    offs = offsets(p)
    raw = bytearray(p.read_bytes())
    start = offs[101] - 8             # the last 8 bytes of event 100's payload, then on
    raw[start:start + 1000] = bytes((i * 53 + 7) % 253 for i in range(1000))
    p.write_bytes(bytes(raw))
    with LogReader(p) as log:
        evs = list(log)
        (pr,) = log.problems
    assert 100 not in [e.number for e in evs]
    assert pr.offset == offs[100] and pr.kind == "corrupt"
    for e in evs:                     # every yielded event is intact
        assert msgs.imu_t.decode(e.data).seq == e.number
