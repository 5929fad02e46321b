"""$HHR_SPRAY_PATTERN: the study task's pattern picks the spray rig's target."""

import pytest

from hhr.config import ConfigError
from hhr.spray import common


def load(monkeypatch, pattern, overrides=()):
    if pattern is None:
        monkeypatch.delenv("HHR_SPRAY_PATTERN", raising=False)
    else:
        monkeypatch.setenv("HHR_SPRAY_PATTERN", pattern)
    return common.load_config(None, overrides)


RIG = ["target.mesh=plate", "target.pos_m=[0.5,0.0,1.0]"]   # procman/spray-sim.procman's default target


def test_torso_patterns_replace_the_rigs_plate_at_the_configs_torso_placement(monkeypatch):
    for pattern, mesh in (("area", "torso-area"), ("strips", "torso-strips"), ("patches", "torso-spots")):
        cfg = load(monkeypatch, pattern, RIG)
        assert cfg.target.mesh == mesh
        assert cfg.target.pos_m == [0.5, 0.0, 0.8] and cfg.target.quat == [1.0, 0.0, 0.0, 0.0]


def test_plate_and_no_pattern(monkeypatch):
    assert load(monkeypatch, "plate", RIG).target.mesh == "plate"
    cfg = load(monkeypatch, None, RIG)
    assert (cfg.target.mesh, cfg.target.pos_m) == ("plate", [0.5, 0.0, 1.0])


def test_unknown_pattern_is_refused_naming_it(monkeypatch):
    with pytest.raises(ConfigError, match="'spots'.*plate, area, strips, patches"):
        load(monkeypatch, "spots", RIG)
