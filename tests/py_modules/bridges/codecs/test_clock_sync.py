"""NTP-style offset and drift estimation."""
import numpy as np
import pytest

from hhr.bridges.codecs.clock_sync import ClockSync, fit_offset_line, offset_delay


def exchange(h1, offset0, drift, d_up, d_down, proc=20.0):
    """One ping/pong with a device clock dev = h + offset0 + drift * h."""
    dev = lambda h: h + offset0 + drift * h
    t2 = dev(h1 + d_up)
    t3 = t2 + proc * (1 + drift)
    t4 = h1 + d_up + proc + d_down
    return h1, t2, t3, t4


def test_symmetric_exchange_gives_the_exact_offset():
    theta, delta = offset_delay(*exchange(1e6, 5000.0, 0.0, 100.0, 100.0))
    assert theta == pytest.approx(5000.0)
    assert delta == pytest.approx(200.0)


def test_asymmetric_delay_errs_by_at_most_half_the_round_trip():
    theta, delta = offset_delay(*exchange(1e6, 5000.0, 0.0, 300.0, 100.0))
    assert abs(theta - 5000.0) <= delta / 2 + 1e-9
    assert theta == pytest.approx(5100.0)


def test_drift_and_offset_recovered_despite_queueing_spikes():
    rng = np.random.default_rng(3)
    dut = ClockSync()
    offset0, drift = -1.2e9, 80e-6
    for k in range(64):
        h1 = 1e6 + k * 100_000.0
        up = 80 + rng.exponential(30) + (5000 if k % 7 == 0 else 0)  # some samples queued behind a burst
        down = 80 + rng.exponential(30)
        dut.add(*exchange(h1, offset0, drift, up, down))
    assert dut.state.drift == pytest.approx(drift, abs=3e-6)
    h = 1e6 + 70 * 100_000.0
    true_dev = h + offset0 + drift * h
    assert abs(dut.host_to_dev(h) - true_dev) < 60
    assert abs(dut.dev_to_host(true_dev) - h) < 60


def test_one_exchange_is_enough_to_map_and_reset_keeps_the_drift_prior():
    dut = ClockSync()
    with pytest.raises(RuntimeError):
        dut.host_to_dev(0)
    for k in range(40):  # 8 s: long enough a span to fit the drift
        dut.add(*exchange(k * 200_000.0, 1000.0, 50e-6, 100, 100))
    dut.reset()
    assert not dut.synced
    dut.add(*exchange(5e6, 9999.0, 50e-6, 100, 100))
    assert dut.synced and dut.state.drift == pytest.approx(50e-6, rel=0.05)
    assert abs(dut.host_to_dev(5e6) - (5e6 + 9999 + 50e-6 * 5e6)) < 5


def test_fit_uses_only_the_low_delay_exchanges():
    h = np.arange(10) * 1e6
    off = np.full(10, 100.0)
    off[::2] += 400  # the queued half is biased
    delay = np.where(np.arange(10) % 2 == 0, 900.0, 100.0)
    theta0, drift, _ = fit_offset_line(h, off, delay)
    assert theta0 == pytest.approx(100.0) and drift == pytest.approx(0.0, abs=1e-12)


def test_no_slope_from_a_short_span_of_noisy_exchanges():
    # 1 s of exchanges with a few ms of noise would give a slope of thousands of ppm
    h = np.arange(10) * 1e5
    off = 1000.0 + np.array([0, 3000, -2000, 0, 4000, 100, -3000, 0, 2000, 50.0])
    delay = np.full(10, 8000.0)
    delay[3] = 200.0
    theta0, drift, h_ref = fit_offset_line(h, off, delay, prior_drift=40e-6)
    assert drift == 40e-6
    assert theta0 == pytest.approx(1000.0 + 40e-6 * (h_ref - h[3]))


def test_consistent_tells_a_clock_that_ran_on_from_a_restarted_one():
    dut = ClockSync()
    for k in range(20):
        dut.add(*exchange(k * 100_000.0, 1e9, 30e-6, 100, 100))
    assert dut.consistent(*exchange(2.5e6, 1e9, 30e-6, 100, 100))
    assert not dut.consistent(*exchange(2.5e6, 0.0, 30e-6, 100, 100))  # rebooted: its clock starts at 0


def imu_through_sync(dut, exchanges, offset0, drift, period_us=5000.0, until_us=12e6):
    """Device times every period_us mapped to host time, with the exchanges added as their t4 passes
    (as the bridge interleaves pongs and IMU frames). Returns the mapped and the true host times."""
    dev = lambda h: h + offset0 + drift * h
    host_of = lambda d: (d - offset0) / (1 + drift)
    ex = list(exchanges)
    d, mapped, true = dev(ex[0][0]), [], []
    while not dut.synced or host_of(d) < until_us:
        while ex and ex[0][3] <= host_of(d):
            dut.add(*ex.pop(0))
        if dut.synced:
            mapped.append(dut.dev_to_host(d))
            true.append(host_of(d))
        d += period_us
    return np.array(mapped), np.array(true)


def test_mapped_times_stay_smooth_as_the_fit_moves():
    # the first second of exchanges waits 1.4 ms in one direction (their offset is off by 0.7 ms), then
    # the link is quiet; the drift (80 ppm) is fitted once the exchanges span 5 s. Each moves the fit:
    # mapped through the fit itself, a 5 ms IMU period would come out as 4.3 ms once (and jump again
    # when the drift fit takes over); slewed in, every period stays within 0.1 % of the true one
    offset0, drift = 2.5e9, 80e-6
    ex = [exchange(1e5 * k, offset0, drift, 1500.0 if k < 10 else 100.0, 100.0) for k in range(120)]
    dut = ClockSync()
    mapped, true = imu_through_sync(dut, ex, offset0, drift)
    dt = np.diff(mapped)
    want = 5000.0 / (1 + drift)
    assert np.all(np.abs(dt - want) < 6), f"period off by up to {np.max(np.abs(dt - want)):.0f} us"
    assert dut.steps == 0
    # and the slewing got there: the last second is mapped right (within the fit's error)
    assert np.all(np.abs(mapped[-200:] - true[-200:]) < 20), np.max(np.abs(mapped[-200:] - true[-200:]))
    assert abs(dut.correction_left_us(true[-1])) < 1


def test_a_large_error_is_stepped_at_once_and_counted():
    # a start-up on a loaded host: the first exchange waited 40 ms (its offset is off by 20 ms), the next
    # is quick. Slewing 20 ms in at 500 ppm would leave commands mistimed for 40 s: step, and say so
    offset0, drift = 1e9, 0.0
    dut = ClockSync()
    dut.add(*exchange(0.0, offset0, drift, 40_000.0, 100.0))
    assert abs(dut.host_to_dev(50_000.0) - (50_000.0 + offset0)) > 19_000
    dut.add(*exchange(100_000.0, offset0, drift, 100.0, 100.0))
    assert dut.steps == 1
    assert abs(dut.host_to_dev(200_000.0) - (200_000.0 + offset0)) < 2
    assert abs(dut.dev_to_host(200_000.0 + offset0) - 200_000.0) < 2


def test_the_two_directions_stay_inverse_and_monotonic_while_slewing():
    offset0, drift = -3e8, -40e-6
    dut = ClockSync()
    dut.add(*exchange(0.0, offset0, drift, 1800.0, 100.0))  # 0.85 ms off
    for k in range(1, 5):
        dut.add(*exchange(1e5 * k, offset0, drift, 100.0, 100.0))
    assert dut.steps == 0 and abs(dut.correction_left_us(5e5)) > 500
    hs = np.arange(-2e5, 4e6, 997.0)
    devs = [dut.host_to_dev(h) for h in hs]
    assert np.all(np.diff(devs) > 0)
    assert max(abs(dut.dev_to_host(d) - h) for d, h in zip(devs, hs)) <= 1
    # a mapped sample stamped before the latest exchange maps as it did before it
    d = dut.host_to_dev(3.5e5)
    before = dut.dev_to_host(d)
    dut.add(*exchange(5e5, offset0, drift, 100.0, 100.0))
    assert abs(dut.dev_to_host(d) - before) <= 1
