"""Make models/hands/leap/right_hand.xml from MuJoCo Menagerie's leap_hand/right_hand.xml.

The only changes (models/hands/leap/SOURCE.md lists them with the reasons):

1. every visual geom (``<geom name="*_visual" ... class="visual" .../>``, collision off:
   contype = conaffinity = 0) is removed, and with it every mesh asset that only they use
   (all but ``tip`` and ``thumb_tip``), so the 8 MB of visual OBJ files are not needed;
2. one pad site per fingertip, ``<if|mf|rf|th>_pad``, is added after the tip geom of the
   distal body: its position is the pad point (on the tip mesh's palmar face) and its
   z axis the outward pad normal (the distal body's -x axis), as hand.toml says;
3. a comment at the top says that the file is a modified copy and where it came from.

Everything else (bodies, joints, ranges, collision boxes, excludes, actuators, sensors,
options, formatting) is left byte for byte. Usage::

    python models/hands/leap/make_collision_model.py MENAGERIE/leap_hand/right_hand.xml \
        models/hands/leap/right_hand.xml
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

KEEP_MESHES = ("tip", "thumb_tip")
# pad point (distal body frame, m) and the site quaternion that turns site z into body -x
# (a rotation of -90 deg about y); the thumb's tip mesh is mirrored in z and longer in -y.
PADS = {"if": "-0.0113 -0.036 0.0145", "mf": "-0.0113 -0.036 0.0145",
        "rf": "-0.0113 -0.036 0.0145", "th": "-0.0113 -0.0463 -0.0145"}
PAD_QUAT = "0.707106781186548 0 -0.707106781186548 0"
HEADER = ("<!-- Collision-only copy of MuJoCo Menagerie's leap_hand/right_hand.xml (MIT, "
          "Copyright 2023 Ananye Agarwal; LICENSE): visual geoms and their meshes removed, "
          "pad sites added. How and why: SOURCE.md. -->\n")


def convert(text: str) -> str:
    """The collision-only text of the menagerie file ``text``."""
    out, n_visual = re.subn(r'\n[ \t]*<geom name="[^"]*_visual"[^>]*/>', "", text)
    if n_visual != 17:
        raise SystemExit(f"expected 17 visual geoms, found {n_visual}: another file version?")

    def mesh(m: re.Match) -> str:
        return m.group(0) if m.group(1) in KEEP_MESHES else ""

    out, n_mesh = re.subn(r'\n[ \t]*<mesh name="([^"]+)" file="[^"]+"/>', mesh, out)
    if n_mesh != 10:
        raise SystemExit(f"expected 10 mesh assets, found {n_mesh}")
    for finger, pos in PADS.items():
        cls = "thumb_tip" if finger == "th" else "tip"
        tip = re.search(rf'\n([ \t]*)<geom name="{finger}_tip" class="{cls}"/>', out)
        if tip is None:
            raise SystemExit(f"no tip geom {finger}_tip")
        site = (f'\n{tip.group(1)}<site name="{finger}_pad" pos="{pos}" quat="{PAD_QUAT}" '
                f'size="0.003" rgba="1 0 0 1"/>')
        out = out[:tip.end()] + site + out[tip.end():]
    return HEADER + out


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[-2].strip(), file=sys.stderr)
        return 2
    src, dst = map(Path, argv)
    Path(dst).write_text(convert(src.read_text(encoding="utf-8")), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
