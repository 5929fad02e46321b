"""hhr.msgs: the one deprecated -> successor mapping (issue 17), checked against the contract in
lcmtypes/README.md and against the generated types themselves."""
from __future__ import annotations

import re
from pathlib import Path

from hhr import msgs

README = Path(__file__).resolve().parents[2] / "lcmtypes" / "README.md"


def test_the_mapping_is_the_readmes_deprecated_list():
    """Every type lcmtypes/README.md lists as deprecated with a ``2`` successor is in SUCCESSOR, and
    nothing else is (paint_state_t is replaced by a different message, paint_update_t)."""
    text = README.read_text().split("Deprecated types:")[1].split("**Sequence")[0]
    listed = set(re.findall(r"`([a-z_]+_t)`", text))
    old = {n for n in listed if not n.endswith("2_t")} - {"paint_state_t", "paint_update_t"}
    assert set(msgs.SUCCESSOR) == old
    assert "paint_state_t" not in msgs.SUCCESSOR


def test_each_successor_is_its_old_type_with_seq_after_utime():
    for old, new in msgs.SUCCESSOR.items():
        before = list(msgs.TYPES[old].__slots__)
        assert list(new.__slots__) == [before[0], "seq", *before[1:]], (old, new.__name__)
        assert before[0] == "utime"


def test_current_type():
    assert msgs.current_type(msgs.state_t) is msgs.state2_t
    assert msgs.current_type(msgs.joint_state_t) is msgs.joint_state2_t
    assert msgs.current_type(msgs.state2_t) is msgs.state2_t        # a successor stands for itself
    assert msgs.current_type(msgs.imu_t) is msgs.imu_t              # never renamed
    assert msgs.current_type(msgs.paint_state_t) is msgs.paint_state_t


def test_with_deprecated_gives_an_old_type_its_successors_entry():
    table = {"hhr.state2_t": 1, "hhr.rigid_body_t": 2, "hhr.paint_state_t": 3}
    out = msgs.with_deprecated(table, prefix="hhr.")
    assert out == {**table, "hhr.state_t": 1}
    assert msgs.with_deprecated({"ee_target2_t": "x", "ee_target_t": "own"}) == {"ee_target2_t": "x", "ee_target_t": "own"}
    assert table == {"hhr.state2_t": 1, "hhr.rigid_body_t": 2, "hhr.paint_state_t": 3}   # not changed in place
