"""hhr-natnet stamps a frame with the time the kernel received it, not the time it was read: on a
loaded host the read comes late (p95 23-38 ms on the hardware-path bench) and so did every pose."""
from __future__ import annotations

import socket
import time

from hhr.bridges.natnet import NatNetConfig, open_socket, recv_stamped


def test_a_datagram_read_late_carries_the_time_it_arrived():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    s = open_socket(NatNetConfig(multicast_group="", interface="127.0.0.1", data_port=port))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sent_us = time.time_ns() // 1000
        tx.sendto(b"frame", ("127.0.0.1", port))
        time.sleep(0.2)                       # the bridge is busy elsewhere
        read_us = time.time_ns() // 1000
        data, recv_us, kernel = recv_stamped(s)
        assert data == b"frame" and kernel
        assert sent_us - 1000 <= recv_us < read_us - 150_000, (sent_us, recv_us, read_us)
    finally:
        s.close()
        tx.close()


def test_realtime_priority_and_receive_stamp_are_checked():
    import pytest
    with pytest.raises(ValueError, match="realtime_priority"):
        NatNetConfig(realtime_priority=120).validate()
    with pytest.raises(ValueError, match="receive_stamp"):
        NatNetConfig(receive_stamp="arrival").validate()


def test_with_receive_stamp_read_the_socket_is_not_stamped():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    s = open_socket(NatNetConfig(multicast_group="", interface="127.0.0.1", data_port=port, receive_stamp="read"))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx.sendto(b"frame", ("127.0.0.1", port))
        deadline = time.monotonic() + 20
        while True:
            try:
                data, _, kernel = recv_stamped(s)
                break
            except BlockingIOError:
                assert time.monotonic() < deadline
                time.sleep(0.01)
        assert data == b"frame" and not kernel
    finally:
        s.close()
        tx.close()
