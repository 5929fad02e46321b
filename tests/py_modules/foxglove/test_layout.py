"""The committed Foxglove layout is the one hhr.foxglove.layout builds, and every plotted path
names a topic and field the export / live server actually produce."""
from __future__ import annotations

import json
import re

from hhr.foxglove import layout, lcmschema
from hhr.foxglove.convert import Converter


def test_committed_layout_is_current():
    assert layout.DEFAULT_OUT.read_text() == layout.to_json(), \
        "config/foxglove/hhr.json is stale: run python -m hhr.foxglove.layout"


def test_every_plot_path_exists():
    d = json.loads(layout.to_json())
    paths, topics = [], []

    def walk(x):
        if isinstance(x, dict):
            if x.get("panelType") == "Plot":
                paths.extend(p["value"] for p in x["config"]["paths"])
            if x.get("panelType") == "Log":
                topics.append(x["config"]["topicToRender"])
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
    walk(d)
    assert len(paths) >= 12 and topics == ["/log"]
    structs = lcmschema.load_structs()
    channel_type = {"STATE_ROBOT": "state2_t", "JOINT_STATE": "joint_state2_t", "JOINT_CMD": "joint_cmd2_t"}
    for p in paths:
        topic, field = re.match(r"^([^.]+)\.(\w+)", p).groups()
        if topic == "/hhr/error":
            assert field in Converter._ERR_SCHEMA["properties"], p
        else:
            assert field in [f.name for f in structs[channel_type[topic]].fields], p


def test_the_writer_writes_the_layout_and_names_a_file_it_cannot_write(tmp_path, capsys):
    out = tmp_path / "sub" / "layout.json"
    assert layout.main(["-o", str(out)]) == 0
    assert out.read_text() == layout.to_json()
    (tmp_path / "file").write_text("")
    assert layout.main(["-o", str(tmp_path / "file" / "layout.json")]) == 2
    err = capsys.readouterr().err
    assert "hhr.foxglove.layout:" in err and "file" in err
