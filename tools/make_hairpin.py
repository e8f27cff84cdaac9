"""Write a hairpin benchmark scene (docs/hairpin.md) for any corridor width and link length.

python tools/make_hairpin.py --width 40 --link 30 --out hairpin_w40_l30.toml
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from manip.scene.hairpin import hairpin, hairpin_toml


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=float, default=50.0, help="corridor width (paper: 50)")
    ap.add_argument("--link", type=float, default=35.0, help="link length (paper's best: 35)")
    ap.add_argument("--out", help="output .toml (default: stdout)")
    args = ap.parse_args(argv)
    try:
        scene = hairpin(args.width, args.link)  # validates
    except ValueError as err:
        print(f"make_hairpin: error: {err}", file=sys.stderr)
        return 2
    text = hairpin_toml(args.width, args.link)
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}: {scene.nlink} links of {args.link:g}, corridor {args.width:g}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
