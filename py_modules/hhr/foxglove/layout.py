"""The hhr layout for the Foxglove app, built with the SDK's layout classes (``foxglove.layouts``).

``python -m hhr.foxglove.layout -o config/foxglove/hhr.json`` writes it; the
committed file is checked against this (tests/py_modules/foxglove). Panels:

- 3D: the world with the robot (ESKF ``robot``, ``truth/robot``, ``mocap/*``)
  and its tool chain, following ``robot``; the task lines and the spray target.
- Plot "position error": ESKF minus truth and the tip's error to EE_TARGET
  (``/hhr/error``), the ESKF's own position standard deviation.
- Plot "joints": measured JOINT_STATE angles (solid) against JOINT_CMD (dashed).
- Log: RIG_STATUS (``/log``).

Series are timed by receive time (an export's log time; live, when hhr-foxglove
got the message), the clock the app plays by in both.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
DEFAULT_OUT = REPO / "config" / "foxglove" / "hhr.json"
COLORS = ["#4e98e2", "#f5774d", "#61cbff", "#b87a00", "#9b59b6"]
JOINTS = ["alpha1", "alpha2", "alpha3", "pitch", "yaw"]


def build():
    import foxglove.layouts as fl

    def series(path, label, color, dashed=False):
        return fl.PlotSeries(value=path, label=label, color=color, timestamp_method="receiveTime",
                             line_style="dashed" if dashed else "solid")

    three_d = fl.ThreeDeePanel(title="robot", config=fl.ThreeDeeConfig(
        follow_tf="robot", fixed_frame="world", follow_mode="follow-position",
        topics={"/scene/drawing": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                "/scene/paint": fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    err = fl.PlotPanel(title="position error", config=fl.PlotConfig(
        paths=[series("/hhr/error.eskf_pos_err_norm_m", "ESKF - truth |pos| (m)", COLORS[0]),
               series("/hhr/error.tip_err_norm_m", "tip - EE_TARGET |pos| (m)", COLORS[1]),
               series("STATE_ROBOT.pos_std[0]", "ESKF pos std x (m)", COLORS[2], dashed=True)],
        show_legend=True, legend_display="top", y_axis_label="m"))
    joints = fl.PlotPanel(title="joints: measured vs commanded", config=fl.PlotConfig(
        paths=[s for i, name in enumerate(JOINTS) for s in (
            series(f"JOINT_STATE.angle[{i}]", f"{name}", COLORS[i]),
            series(f"JOINT_CMD.angle[{i}]", f"{name} cmd", COLORS[i], dashed=True))],
        show_legend=True, legend_display="top", y_axis_label="rad (m for the gantry)"))
    log = fl.LogPanel(title="RIG_STATUS", config=fl.LogConfig(topic_to_render="/log", show_name=True,
                                                                 show_level=True, show_time=True))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1.3, content=three_d),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=1, content=err),
            fl.SplitItem(proportion=1, content=joints),
            fl.SplitItem(proportion=0.8, content=log)]))]))


def to_json() -> str:
    import json
    return json.dumps(json.loads(build().to_json()), indent=2, sort_keys=True) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write the layout (on the process skeleton: ``--help``; a file that cannot be written exits 2
    with ``prog: why``)."""
    from hhr import process
    prog = "python -m hhr.foxglove.layout"
    ap = process.parser(prog, __doc__, config=False, bus=False)
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUT), help="where to write the layout JSON")

    def run(proc: process.Process, a: argparse.Namespace) -> int:
        out = Path(a.output)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(to_json())
        except OSError as e:
            return proc.fail(f"{out}: {e.strerror or e}", process.EXIT_CONFIG_ERROR)
        print(out)
        return process.EXIT_OK
    return process.main(prog, ap, run, argv)


if __name__ == "__main__":
    sys.exit(main())
