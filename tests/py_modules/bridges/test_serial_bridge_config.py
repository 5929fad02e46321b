"""The bridge's configs load, and bad ones are refused with the key named."""
import pytest

from hhr import config
from hhr.bridges.serial_bridge import SerialBridgeConfig, main


@pytest.mark.parametrize("name,robot", [("single_axis_serial", "single_axis"), ("inkjet_serial", "inkjet"),
                                        ("five_axis_servos_serial", "servos")])
def test_shipped_configs_load(repo, name, robot):
    cfg = config.load(SerialBridgeConfig, repo / "config" / "robots" / f"{name}.toml")
    assert cfg.robot == robot and cfg.port


def test_bad_values_name_the_key(repo):
    with pytest.raises(config.ConfigError, match="robot"):
        config.load(SerialBridgeConfig, None, ["robot=delta"])
    with pytest.raises(config.ConfigError, match="keepalive_hz"):
        config.load(SerialBridgeConfig, None, ["keepalive_hz=5"])
    with pytest.raises(config.ConfigError, match="unknown key"):
        config.load(SerialBridgeConfig, None, ["baud_rate=9600"])
    with pytest.raises(config.ConfigError, match="realtime_priority"):
        config.load(SerialBridgeConfig, None, ["realtime_priority=100"])


def test_cli_refuses_a_missing_port_and_a_bad_config(capsys):
    assert main(["--robot", "single_axis"]) == 2
    assert "no serial port" in capsys.readouterr().err
    assert main(["--port", "/dev/null", "--set", "ping_hz=-1"]) == 2
    assert "ping_hz" in capsys.readouterr().err
