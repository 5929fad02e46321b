"""The assistance modes of ch. 7.3.1 in the planner core, and the paint model core."""
import numpy as np
import pytest

from hhr.spray import common, config as C
from hhr.spray.paint_process import PaintModel
from hhr.spray.planner_process import PlannerCore
from hhr.spray.render import face_colours, render

Q = (np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0)   # gantry (body y) vertical, sweep (body z) along world -y


@pytest.fixture(scope="module")
def target():
    cfg = C.load(None, ["target.mesh=plate", "target.pos_m=[0.5, 0.0, 1.0]"])
    return common.world_target(cfg)


def _core(target, mode, **over):
    sets = [f"process.mode={mode}", "target.mesh=plate"] + [f"{k}={v}" for k, v in over.items()]
    return PlannerCore(C.load(None, sets), target)


def _sweep(core, n=12, trigger=True, y0=0.05):
    core.on_trigger(trigger)
    outs = []
    for k in range(n):
        now = 1_000_000 + k * 100_000
        core.on_joint(now, 0.0, 0.0)
        out = core.on_pose(now, (0.30, y0 - 0.015 * k, 1.0), Q, (0.0, -0.15, 0.0))
        outs.append((now, out))
    return outs


def test_manual_valve_follows_trigger_and_carriage_stays_centred(target):
    for pressed in (True, False):
        core = _core(target, "manual")
        for now, (g, arrive, on, off) in _sweep(core, 3, pressed):
            assert g == 0.0 and arrive == now + 100_000
            assert (on == [now]) == pressed and (off[0] == now) != pressed
        assert core.paint.max() == 0    # manual mode never simulates paint of its own


def test_semi_holds_carriage_and_opens_valve_over_the_pattern(target):
    core = _core(target, "semi")
    outs = _sweep(core)
    assert all(o[0] == 0.0 for _, o in outs)
    assert any(o[2] for _, o in outs)             # some open events ...
    assert not all(o[2] for _, o in outs)          # ... but not everywhere


def test_semi_parks_the_carriage_at_the_centre_wherever_it_is(target):
    """Ch. 7.3.1: in semi mode the nozzle stays put on the robot, as in manual, at the gantry's
    centre. On hardware the carriage is elsewhere after homing (hhr-fw-sim homes to the limit
    switch): a semi planner that held it "where it is" parked it wherever the homing move was
    when the first decision came (-60 mm on the spray-hw rig), spraying a line beside the one the
    person aims. The valve is still planned for where the nozzle is now."""
    core = _core(target, "semi")
    core.on_trigger(True)
    for k in range(4):
        now = 1_000_000 + k * 100_000
        core.on_joint(now, -0.06 + 0.01 * k, 0.1)        # on its way back from the home switch
        g, _, _, _ = core.on_pose(now, (0.30, 0.05 - 0.015 * k, 1.0), Q, (0.0, -0.15, 0.0))
        assert g == 0.0
    assert core.last_decision.positions_m[0] == pytest.approx(-0.03)   # planned where it is


def test_auto_moves_carriage_within_stroke_and_schedules_the_valve(target):
    core = _core(target, "auto")
    outs = _sweep(core)
    gs = np.array([o[0] for _, o in outs])
    assert np.all(np.abs(gs) <= 0.07 + 1e-12) and np.ptp(gs) > 0
    # schedules: ascending times inside [now, now + 2 periods]
    for now, (_, _, on, off) in outs:
        ev = sorted(on + off)
        assert all(now <= t <= now + 200_000 for t in ev)
        if on:
            assert max(off) > max(on)              # a dead man's close after the last open


def test_released_trigger_shuts_valve_in_auto(target):
    core = _core(target, "auto")
    for now, (_, _, on, off) in _sweep(core, trigger=False):
        assert on == [] and off == [now]
    assert core.counters["trigger_released"] > 0


def test_bad_state_status_holds_safe_output(target):
    core = _core(target, "auto")
    core.on_trigger(True)
    core.on_joint(1_000_000, 0.02, 0.0)
    g, _, on, off = core.on_pose(1_000_000, (0.30, 0.0, 1.0), Q, (0, -0.15, 0), status_ok=False)
    assert g == 0.02 and on == [] and off == [1_000_000]


def test_paint_sync_adopts_truth_plus_newer_predictions(target):
    core = _core(target, "auto")
    _sweep(core, 12)
    predicted = core.paint.copy()
    assert predicted.max() > 0
    truth = np.zeros(target.n_cells)
    # truth as of before any decision: every prediction is re-added
    assert core.on_paint_state(0, target.name, truth)
    assert np.allclose(core.paint, predicted)
    # truth from far in the future: nothing of ours is newer
    assert core.on_paint_state(10**12, target.name, truth + 0.5)
    assert np.allclose(core.paint, 0.5)
    assert not core.on_paint_state(0, "other-mesh", truth)


def test_paint_model_paints_only_while_valve_open_and_conserves(target):
    cfg = C.load(None, ["target.mesh=plate", "target.pos_m=[0.5, 0.0, 1.0]"])
    dut = PaintModel(cfg, target)
    dut.carriage.add(0, 0.0)
    dut.valve.add(0, 0.0)
    dut.valve.add(500_000, 1.0)
    for k in range(11):
        dut.on_pose(k * 100_000, (0.30, 0.05 - 0.015 * k, 1.0), Q)
    # open for 0.5 s of the 1 s: half the flow's worth emitted, all of it landed or missed
    assert dut.emitted == pytest.approx(0.5 * cfg.nozzle.flow, rel=1e-9)
    assert (dut.paint * target.areas).sum() + dut.missed == pytest.approx(dut.emitted, rel=1e-9)
    painted_y = target.centroids[dut.paint > 0, 1]
    assert painted_y.max() < 0.05 - 0.015 * 5 + 0.05     # nothing where the nozzle was before opening (6σ tail)
    dut.on_pose(5_000_000, (0.30, 0.0, 1.0), Q)            # a 4 s gap is not painted across
    assert dut.gaps == 1


def test_paint_model_waits_for_late_valve_reports_and_casts_once_per_step(target):
    """Poses at the IMU's 1 kHz; the valve's report (VALVE_STATE) comes 8 ms after it switched:
    painted paint.lag_s late, the open is in before its poses are painted, and the rays are cast
    once per paint step, not once per pose."""
    def run(lag_s):
        cfg = C.load(None, ["target.mesh=plate", "target.pos_m=[0.5, 0.0, 1.0]", f"paint.lag_s={lag_s}"])
        dut = PaintModel(cfg, target)
        dut.carriage.add(0, 0.0)
        dut.valve.add(0, 0.0)
        steps = 0
        for k in range(1001):
            u = k * 1000
            if u == 508_000:
                dut.valve.add(500_000, 1.0)      # heard now, stamped with when it opened
            steps += dut.feed(u, (0.30, 0.05 - 0.15 * u * 1e-6, 1.0), Q)
        return dut, steps + dut.flush(), cfg
    dut, steps, cfg = run(0.02)
    assert dut.emitted == pytest.approx(0.5 * cfg.nozzle.flow, rel=1e-9)
    assert 99 <= steps <= 101                     # 0.5 s open / 5 ms steps
    late, _, _ = run(0.0)                         # no lag: the first paint step of the open is lost
    assert late.emitted < 0.5 * cfg.nozzle.flow * (1 - 0.004)


def test_colours_follow_ch_7_2_1(tmp_path, target):
    req = np.array([1.0, 1.0, 1.0, 0.0, 0.0])
    paint = np.array([0.0, 1.0, 2.0, 0.0, 1.0])
    col = face_colours(paint, req)
    assert col[0, 2] > 0.8 and col[0, 1] < 0.5      # blue: needs paint
    assert col[1, 1] > 0.7 and col[1, 0] < 0.3      # green: done
    assert col[2, 0] > 0.8 and col[2, 1] < 0.3      # red: overdosed
    assert np.all(col[3] == 1.0)                    # white: outside, clean
    assert col[4, 0] > 0.8 and col[4, 2] < 0.3      # red: outside, sprayed
    p = tmp_path / "paint.png"
    render(target, np.where(target.required > 0, 0.5, 0.0), str(p), view_dir=(1, 0, 0), title="t")
    assert p.stat().st_size > 5000 and p.read_bytes()[:4] == b"\x89PNG"
