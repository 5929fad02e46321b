"""The spray demos' manual person (hhr.demo.demo_manual_trigger): the spray study's simulated
person along the demo world's path, aiming at the target the rig's own scorer paints."""
import json

import numpy as np
import pytest

from hhr import REPO_ROOT, config as hcfg
from hhr.demo import RIGS, demo_manual_trigger, demo_world, rig_target
from hhr.rig import load
from hhr.sim.world import SimConfig
from hhr.studies.spray_person import aim_track, on_pattern


@pytest.mark.parametrize("rig", ["spray", "spray-hw-sim", "inkjet-hw-sim"])
def test_the_manual_person_presses_over_the_rigs_own_pattern_only(rig):
    spec = RIGS[rig]
    config = load(REPO_ROOT / spec.config)
    world, target = demo_world(spec, config), rig_target(config)
    # the target the rig's scorer paints (spray: the plate the rig sets with --set, not the config's torso)
    assert target.name == ("inkjet-card" if rig.startswith("inkjet") else "plate")
    presses = json.loads(demo_manual_trigger(spec.sim_seconds, world, target, spec.aim_radius_m))
    assert presses and all(b > a for a, b in presses)
    w = hcfg.load(SimConfig, REPO_ROOT / world, [])
    t, y, z, _row = aim_track(w.hand.waypoints, spec.sim_seconds)
    pressed = np.zeros(len(t), bool)
    for a, b in presses:
        pressed |= (t >= a) & (t < b)
    # held over the pattern (give the reaction time's lag: 0.12 s + 3 sd at the sweep speed), not the plate's width
    near = on_pattern(y, z, target, spec.aim_radius_m + (0.12 + 3 * 0.08) * w.hand.speed_mps)
    assert pressed.mean() < 0.5
    assert near[pressed].mean() > 0.95


def test_a_world_whose_aim_misses_the_pattern_is_refused(tmp_path):
    world = tmp_path / "high.toml"     # sweeps a metre above the plate
    world.write_text('[hand]\npath = "waypoints"\nwaypoints = [[0.0, 0.3, 0.2, 2.0], [5.0, 0.3, -0.2, 2.0]]\n')
    config = load(REPO_ROOT / RIGS["spray"].config)
    with pytest.raises(ValueError, match="never crosses"):
        demo_manual_trigger(5.0, str(world), rig_target(config))


def test_a_manual_run_too_short_to_reach_the_pattern_says_so_and_starts_nothing(tmp_path):
    import io

    from hhr.demo import _spray_run
    spec = RIGS["spray"]
    out = io.StringIO()
    assert _spray_run(load(REPO_ROOT / spec.config), tmp_path / "manual", "manual", 1.0, 1.0, False, out, spec) is None
    assert "no manual run" in out.getvalue() and "never crosses" in out.getvalue()
    assert not any((tmp_path / "manual").iterdir())     # no process ran
