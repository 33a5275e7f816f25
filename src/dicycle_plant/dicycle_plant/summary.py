"""Summary of a run's state CSV (as written by scripted_torque's record_csv)."""
from __future__ import annotations

import csv
import math
import sys


def summarize(path: str, settle_band: float = math.radians(0.5)) -> dict:
    """Key figures of a run: duration, peak |pitch|, settling time into +-settle_band [rad]."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    if not rows:
        raise ValueError(f"{path} holds no state rows")
    settle = None
    for r in reversed(rows):
        if abs(r["pitch"]) > settle_band:
            break
        settle = r["t"]
    return {
        "samples": len(rows),
        "duration_s": rows[-1]["t"] - rows[0]["t"],
        "initial_pitch_deg": math.degrees(rows[0]["pitch"]),
        "peak_abs_pitch_deg": max(abs(math.degrees(r["pitch"])) for r in rows),
        "settling_time_s": settle,
        "final_pitch_deg": math.degrees(rows[-1]["pitch"]),
        "final_speed_m_s": rows[-1]["x_dot"],
        "distance_m": rows[-1]["x"] - rows[0]["x"],
        "peak_abs_wheel_torque_Nm": max(abs(r["wheel_torque"]) for r in rows),
    }


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    for key, value in summarize(argv[0]).items():
        if isinstance(value, float):
            value = f"{value:.4g}"
        print(f"  {key:28s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
