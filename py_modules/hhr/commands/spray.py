"""``hhr spray ...``: look at the spray rig's targets and paint without running a rig."""
from __future__ import annotations

import sys


def register(sub):
    p = sub.add_parser("spray", help="spray rig tools: list targets, draw a target or a paint state")
    ss = p.add_subparsers(dest="spray_cmd", metavar="SUBCOMMAND")
    t = ss.add_parser("targets", help="list the built-in targets with their cell counts")
    t.set_defaults(func=_targets)
    i = ss.add_parser("image", help="draw a target's pattern (or a paint .npy) in the ch. 7.2.1 colours")
    i.add_argument("target", help="built-in target name or mesh file")
    i.add_argument("out", help="PNG to write")
    i.add_argument("--paint", default=None, help=".npy of paint per cell (default: the required pattern at 50 %%)")
    i.add_argument("--view", default="1,0,0", help="view direction x,y,z in the target frame (default 1,0,0)")
    i.set_defaults(func=_image)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _targets(args) -> int:
    from hhr.spray.mesh import BUILTIN, load_target
    for name in BUILTIN:
        t = load_target(name)
        print(f"{name:14s} cells {t.n_cells:6d}  target cells {int((t.required > 0).sum()):5d}  "
              f"area {t.areas.sum():.4f} m²")
    return 0


def _image(args) -> int:
    import numpy as np

    from hhr.spray.mesh import MeshError, load_target
    from hhr.spray.render import render
    try:
        t = load_target(args.target)
        view = [float(x) for x in args.view.split(",")]
        if len(view) != 3:
            raise ValueError("--view needs x,y,z")
        paint = np.load(args.paint) if args.paint else 0.5 * t.required
        if paint.shape != (t.n_cells,):
            raise ValueError(f"{args.paint}: expected {t.n_cells} values, got {paint.shape}")
    except (MeshError, ValueError, OSError) as e:
        print(f"hhr spray image: {e}", file=sys.stderr)
        return 2
    render(t, paint, args.out, view_dir=view, title=t.name)
    return 0
