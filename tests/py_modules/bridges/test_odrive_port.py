"""hhr-odrive-bridge's OdrivePort without a drive: a request whose write times out (the drive's end
not reading: a pty whose reader stalled) is reported lost, never left to be waited for forever."""
import serial

from hhr.bridges.odrive_bridge import OdrivePort


class StalledLine:
    """A serial port whose writes time out while ``stalled``; nothing to read."""

    def __init__(self):
        self.stalled = True
        self.written = []
        self.in_waiting = 0

    def write(self, b):
        if self.stalled:
            raise serial.SerialTimeoutException("Write timeout")
        self.written.append(b)

    def read(self, n):
        return b""

    def close(self):
        pass


def test_a_request_whose_write_times_out_is_reported_lost_and_the_drive_resynced():
    port = OdrivePort("/dev/null-odrive", 115200, True, 0.01)
    port.ser = StalledLine()
    assert port.request("f", 0, "f 0")
    out = port.replies()
    # it was not sent, so no reply can come: lost at once (the feedback round waiting for it ends)
    assert out == [("f", 0, None)]
    assert port.counts["requests_not_sent"] == 1 and port.counts["tx_timeouts"] == 1
    assert not port.busy()
    # part of the line may have gone out: the next thing sent is the resync probe
    port.ser.stalled = False
    assert port.request("f", 1, "f 1")
    port.replies()
    assert port.ser.written and port.ser.written[0].startswith(b"r hhr.sync")
