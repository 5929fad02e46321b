"""`hhr calibrate camera`: camera intrinsics from ChArUco board images (for hhr-aruco)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def _calibrate_subparsers(subparsers):
    """The `calibrate` command's own subcommands, shared with other modules' `hhr calibrate ...`."""
    parser = subparsers.choices.get("calibrate")
    if parser is None:
        parser = subparsers.add_parser("calibrate", help="calibrate a camera or a robot")
        parser.add_subparsers(dest="what", metavar="WHAT")
    for action in parser._actions:  # argparse keeps no public handle on a parser's subparsers
        if isinstance(action, argparse._SubParsersAction):
            return action
    return parser.add_subparsers(dest="what", metavar="WHAT")


def register(subparsers):
    p = _calibrate_subparsers(subparsers).add_parser(
        "camera", help="intrinsics from ChArUco images", description=__doc__)
    p.add_argument("images", help="folder of images of a ChArUco board from many angles")
    p.add_argument("--out", required=True, help="JSON to write (K, dist, size, rms)")
    p.add_argument("--squares", default="7x5", help="board squares XxY (default 7x5)")
    p.add_argument("--square-m", type=float, default=0.03)
    p.add_argument("--marker-m", type=float, default=0.022)
    p.add_argument("--dictionary", default="DICT_4X4_50")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    import cv2

    from hhr.bridges.codecs.aruco_track import CharucoSpec, calibrate_charuco
    try:
        sx, sy = (int(v) for v in args.squares.lower().split("x"))
    except ValueError:
        print(f"hhr calibrate camera: --squares must look like 7x5, got {args.squares!r}", file=sys.stderr)
        return 2
    if not hasattr(cv2.aruco, args.dictionary):
        print(f"hhr calibrate camera: unknown dictionary {args.dictionary!r}", file=sys.stderr)
        return 2
    folder = Path(args.images)
    files = sorted(f for f in folder.glob("*") if f.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"))
    if not files:
        print(f"hhr calibrate camera: no images in {folder}", file=sys.stderr)
        return 2
    read = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]
    imgs = [i for i in read if i is not None]   # an unreadable file is skipped (it was, but its size was read)
    spec = CharucoSpec(args.dictionary, sx, sy, args.square_m, args.marker_m)
    try:
        K, dist, rms, used = calibrate_charuco(imgs, spec)
    except ValueError as e:
        print(f"hhr calibrate camera: {e}", file=sys.stderr)
        return 1
    h, w = imgs[0].shape[:2]
    Path(args.out).write_text(json.dumps({"K": K.tolist(), "dist": list(map(float, dist)), "size": [w, h],
                                          "rms_px": rms, "views": used}, indent=2))
    print(f"calibrated from {used} of {len(files)} images, RMS {rms:.3f} px -> {args.out}")
    return 0
