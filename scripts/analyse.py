"""Analyse one bag or a whole protocol folder into a report folder.

    python scripts/analyse.py BAG_OR_PROTOCOL_FOLDER [--out REPORT_DIR] [--no-figures]

BAG: a rosbag2 folder (MCAP or sqlite3) or a rosbag1 file, e.g. a real vehicle's Imu-only bag.
PROTOCOL_FOLDER: the output of scripts/protocol.py (index.jsonl + bags).
Writes report.json (every number), report.md (summary, swing-frequency table beside the
paper's 1.076-1.174 Hz and 0.881 Hz, printed vs corrected conditions) and PNG figures.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from dicycle_analysis.bags import BagError
from dicycle_analysis.report import analyse_protocol


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("path")
    parser.add_argument("--out")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--include-failed", action="store_true",
                        help="average runs that did not end balanced too (they are flagged either way)")
    args = parser.parse_args(argv)
    out = args.out or os.path.join(os.path.abspath(args.path).rstrip("/") + "-report")
    start = time.monotonic()
    try:
        report = analyse_protocol(args.path, out, figures=not args.no_figures, include_failed=args.include_failed)
    except BagError as err:
        print(f"analyse: {err}", file=sys.stderr)
        return 2
    print(f"analysed {len(report['runs'])} bag(s) in {time.monotonic() - start:.2f} s "
          f"({len(report['errors'])} not readable); report in {out}")
    if report["not_balanced"]:
        print(f"  {len(report['not_balanced'])} run(s) did not end balanced: "
              f"{'included in' if args.include_failed else 'left out of'} the averages (report.md lists them)")
    for cond, row in report["swing_cells"].items():
        print(f"  {cond:<14} " + "  ".join(
            f"{s} {'-' if c['mean_hz'] is None else format(c['mean_hz'], '.3f')}"
            + (f"±{c['sd_hz']:.3f}" if c["sd_hz"] is not None else "") + f" ({c['n']}/{c['runs']})"
            for s, c in row.items()) + " Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
