"""Offline analysis of bags: the numbers of one bag, and a protocol folder's report (JSON,
Markdown, PNG figures a reader of the paper recognises). Same pipeline as the live node.

Works on the project's bags (rosbag2, MCAP or sqlite3) and on any bag holding only
sensor_msgs/Imu from a real vehicle (rosbag1 or rosbag2): the Imu-only path runs the project's
IMU-only Kalman filter over the samples (dicycle_analysis.imu_kalman, noise from the data) and
shows the accelerometer tilt alone beside it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dicycle_plant.params import GRAVITY

from .axis_check import axis_warnings
from .bags import BagError, custom_data, dicycle_typestore, open_reader, salvage, stopped_at
from .closed_loop import as_dict as loop_dict
from .closed_loop import loop_margins
from .imu_kalman import kalman_tilt
from .pipeline import (
    ImuTilt,
    SwingAnalyzer,
    controller_gains,
    margins_for,
    pendulum_terms,
    rate_at_zero_crossings,
    tilt_sample,
)
from .resonance import inverse_region, margins, response_gain
from .spectrum import BOOTSTRAP, SpectrumError

PAPER = {"bump": (1.076, 1.174), "rapid_stop": (0.881, 0.881)}
SOURCE_NAMES = {
    "estimate": "estimator tilt",
    "ground_truth": "ground-truth pitch",
    "kalman": "Kalman tilt of the IMU (IMU-only filter)",
    "imu": "accelerometer tilt of the IMU alone (no filter)",
}
MAIN_SOURCES = ("estimate", "ground_truth", "kalman", "imu")  # the first present is the main one
MIN_SWING_TILT = math.radians(0.05)  # a tilt "swing" with less rms [rad] is a still IMU's wander
DISAGREE = 0.05  # sources whose frequencies differ by more than this share disagree
MIN_CONFIDENCE = 0.3  # below it (or with the peak on a band edge) a run shows "no clear swing"


@dataclass(frozen=True)
class AnalysisOptions:
    """What the user chose: the IMU's mount (None: from gravity at the start, printed) and the
    band searched for the swing [Hz] (clipped to each signal's Nyquist frequency, with a note)."""

    axes: object = None  # dicycle_estimator.tracker.AxisMap or None (auto)
    f_min: float = 0.3
    f_max: float = 5.0
    windows: tuple = ()  # ((start, end), ...) [s] from the bag's first sample: one result each

    def __post_init__(self):
        if not (
            math.isfinite(self.f_min)
            and math.isfinite(self.f_max)
            and 0.0 <= self.f_min < self.f_max
        ):
            raise BagError(f"band must be 0 <= F_MIN < F_MAX [Hz], got {self.f_min}:{self.f_max}")
        for start, end in self.windows:
            if not (math.isfinite(start) and math.isfinite(end) and 0.0 <= start < end):
                raise BagError(f"a window must be 0 <= START < END [s], got {start}:{end}")


DEFAULT_OPTIONS = AnalysisOptions()


def clear_swing(est, min_rms: float = 0.0) -> bool:
    """A swing the tables may average: a peak inside the band holding >= MIN_CONFIDENCE of its
    power (white noise reads below 0.3, a clean swing above 0.8: test_analysis_core.py), and
    with min_rms, at least that rms in its lobe (+-2 native bins), in the signal's unit."""
    clear = math.isfinite(est.frequency) and not est.at_edge and est.confidence >= MIN_CONFIDENCE
    if clear and min_rms > 0.0:
        f, power = np.asarray(est.freqs), np.asarray(est.power)
        lobe = np.abs(f - est.frequency) <= 2.0 * est.resolution
        clear = float(np.sum(power[lobe]) * (f[1] - f[0])) >= min_rms * min_rms
    return bool(clear)


SOURCES = (
    ("estimate", "/tilt", "frame"),
    ("ground_truth", "/state", "frame"),
    ("rider", "/state", "rider"),
    ("kalman", None, "frame"),
    ("imu", None, "frame"),
    ("drive", "/state", "frame"),
)
K3_GRID = np.linspace(1.0, 200.0, 200)


def _imu_topic(counts: dict):
    """The frame's raw samples; a bag of ours also holds the estimator's /imu/data, another
    device's bag may hold only /imu/data (counts: {Imu topic: messages}, rider topics left out)."""
    preferred = [t for t in ("/imu/data_raw", "/imu/data") if t in counts]
    return preferred[0] if preferred else max(sorted(counts), key=counts.get, default=None)


class _Collector:
    """The analyzers of one bag, fed message by message."""

    def __init__(self, options):
        self.analyzers = {
            name: SwingAnalyzer(window=math.inf, f_min=options.f_min, f_max=options.f_max)
            for name, _, _ in SOURCES
        }
        self.imu = ImuTilt(options.axes)
        self.options = options
        self.raw = ([], [], [])  # the Imu samples: stamps [ns], accel, gyro (sensor axes)
        self.kalman = None  # what imu_kalman says of its run, once run

    def wanted(self, imu_topic) -> dict:
        """{topic: type} read (by name and type: another bag's /state may be something else)."""
        wanted = {
            "/tilt": "dicycle_msgs/msg/TiltEstimate",
            "/state": "dicycle_msgs/msg/PlantState",
        }
        if imu_topic:
            wanted[imu_topic] = "sensor_msgs/msg/Imu"
        return wanted

    def feed(self, topic, msgtype, msg) -> None:
        a = self.analyzers
        if topic == "/state":
            for name in ("ground_truth", "rider"):
                s = tilt_sample(msgtype, msg, "rider" if name == "rider" else "frame")
                a[name].add(*s)
            # the driving (wheel-centre) acceleration, the fourth panel of Figs 9-10
            a["drive"].add(s[0], float(msg.x_ddot), math.nan)
        elif topic == "/tilt":
            s = tilt_sample(msgtype, msg)
            if math.isfinite(s[1]):
                a["estimate"].add(*s)
        else:
            for s in self.imu.add(msg):
                a["imu"].add(*s)
            acc, w = msg.linear_acceleration, msg.angular_velocity
            self.raw[0].append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            self.raw[1].append((acc.x, acc.y, acc.z))
            self.raw[2].append((w.x, w.y, w.z))

    def result(self, imu_topic, note=None):
        for s in self.imu.flush():
            self.analyzers["imu"].add(*s)
        axes = f"{self.imu.axes.forward} forward, {self.imu.axes.up} up" if self.imu.axes else None
        if (
            self.imu.axes
            and len(self.raw[0]) >= 16
            and len(self.analyzers["estimate"].samples) < 16
        ):
            # no estimator in the bag (a real vehicle's): the project's filter on its samples
            order = np.argsort(np.asarray(self.raw[0]), kind="stable")
            samples, self.kalman = kalman_tilt(
                *([c[i] for i in order] for c in self.raw), self.imu.axes
            )
            for s in samples:
                self.analyzers["kalman"].add(*s)
        warnings = axis_warnings(self.raw[1], self.raw[2], self.imu.axes) if self.imu.axes else []
        return self.analyzers, imu_topic, axes, note, self.kalman, warnings


def _collect(path, typestore, options=DEFAULT_OPTIONS):
    """({source: SwingAnalyzer}, Imu topic, axes, damage note or None) from one pass over the
    needed topics of a bag. A damaged rosbag2 bag is salvaged (dicycle_analysis.bags.salvage):
    what is readable is analysed, and the note says what was lost."""
    try:
        return _collect_reader(path, typestore, options)
    except BagError as err:
        if Path(path).is_file() and Path(path).suffix == ".bag":
            raise
        try:
            messages, why = salvage(path)
        except Exception:
            raise err from None
        counts = {}
        for m in messages:
            if m.msgtype == "sensor_msgs/msg/Imu" and not m.topic.startswith("/rider"):
                counts[m.topic] = counts.get(m.topic, 0) + 1
        c = _Collector(options)
        imu_topic = _imu_topic(counts)
        wanted = c.wanted(imu_topic)
        used = 0
        for m in sorted(messages, key=lambda m: m.stamp_ns):
            if wanted.get(m.topic) != m.msgtype:
                continue
            try:
                msg = typestore.deserialize_cdr(m.raw, m.msgtype)
            except Exception:
                continue
            c.feed(m.topic, m.msgtype, msg)
            used += 1
        if not used:
            raise err from None
        return c.result(
            imu_topic,
            f"damaged bag ({err}); analysed the {used} readable messages of the "
            f"topics it needs ({why}; {stopped_at(messages)})",
        )


def _collect_reader(path, typestore, options):
    c = _Collector(options)
    reader = open_reader(path, typestore)
    try:
        counts = {}
        for conn in reader.connections:
            if conn.msgtype == "sensor_msgs/msg/Imu" and not conn.topic.startswith("/rider"):
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        imu_topic = _imu_topic(counts)
        wanted = c.wanted(imu_topic)
        conns = [conn for conn in reader.connections if wanted.get(conn.topic) == conn.msgtype]
        try:
            for conn, _, raw in reader.messages(connections=conns) if conns else ():  # [] = all
                c.feed(conn.topic, conn.msgtype, reader.deserialize(raw, conn.msgtype))
        except Exception as err:
            raise BagError(f"bag {path} is corrupt or truncated: {err}") from err
    finally:
        reader.close()
    return c.result(imu_topic)


def _windowed(analyzers: dict, window) -> dict:
    """Copies of the analyzers holding only the samples in [start, end] s from the bag's first
    sample (over all sources)."""
    firsts = [a.samples[0][0] for a in analyzers.values() if a.samples]
    t0 = min(firsts) if firsts else 0.0
    out = {}
    for name, a in analyzers.items():
        b = SwingAnalyzer(window=a.window, segment=a.segment, f_min=a.f_min, f_max=a.f_max)
        b.samples.extend(s for s in a.samples if t0 + window[0] <= s[0] <= t0 + window[1])
        out[name] = b
    return out


def analyse_runs(path, typestore=None, options=DEFAULT_OPTIONS) -> list:
    """The results of one bag: one, or one per window of options.windows (the bag read once);
    a window that holds too few samples is a BagError naming it."""
    if not options.windows:
        return [analyse_bag(path, typestore, options)]
    typestore = typestore or dicycle_typestore()
    collected = _collect(Path(path), typestore, options) if Path(path).exists() else None
    return [
        analyse_bag(path, typestore, options, window=w, collected=collected)
        for w in options.windows
    ]


def after_live_changes(params: dict, changes) -> tuple:
    """(the parameters in force after the run's live changes, a note saying so, or ''): the
    recorded parameters are the start's; the bag's live_parameter_changes (graph.py's audit)
    say what changed, when."""
    if not isinstance(changes, list) or not changes or not params:
        return params, ""
    params = {node: dict(values) for node, values in params.items()}
    said = []
    for change in changes:
        node, name = change.get("node"), change.get("name")
        if isinstance(params.get(node), dict) and name is not None:
            params[node][name] = change.get("value")
            said.append(
                f"{node}.{name} {change.get('was')!r} -> {change.get('value')!r} at t = "
                f"{float(change.get('t', math.nan)):.3f} s"
            )
    if not said:
        return params, ""
    return params, (
        f"parameters changed live during the run ({'; '.join(said)}): the margins are of the "
        "loop after the last change; the swing figures cover the whole bag"
    )


def analyse_bag(
    path, typestore=None, options=DEFAULT_OPTIONS, window=None, collected=None
) -> dict:
    """Every number of one bag (or of its samples in window = (start, end) s from its first
    sample): per source, swing frequency of tilt / rate / acceleration, tilt range, theta_dot0;
    margins (printed and corrected) and the inverse-problem region."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    typestore = typestore or dicycle_typestore()
    try:
        custom = custom_data(path) if path.is_dir() else {}
    except BagError:
        custom = {}  # no readable metadata.yaml: a damaged bag, salvaged below
    analyzers, imu_topic, imu_axes, damage, kalman, axis_notes = collected or _collect(
        path, typestore, options
    )
    if window is not None:
        analyzers = _windowed(analyzers, window)
        if all(len(a.samples) < 16 for a in analyzers.values()):
            raise BagError(
                f"bag {path}: the window {window[0]:g}-{window[1]:g} s holds fewer than 16 samples"
            )
    params = custom.get("parameters", {}) if isinstance(custom.get("parameters"), dict) else {}
    params, live_note = after_live_changes(params, custom.get("live_parameter_changes"))
    result = custom.get("dicycle_result") if isinstance(custom.get("dicycle_result"), dict) else {}
    out = {
        "bag": str(path),
        "scenario": custom.get("scenario"),
        "subject": custom.get("subject"),
        "repeat": custom.get("repeat"),
        "seed": custom.get("seed"),
        "imu_topic": imu_topic,
        "imu_axes": imu_axes,
        "imu_axes_from": None
        if imu_axes is None
        else ("given" if options.axes else "gravity over the first samples (auto)"),
        "verdict": result.get("verdict"),
        "verdict_line": result.get("verdict_line"),
        "numerics": result["plant"].get("numerics")
        if isinstance(result.get("plant"), dict)
        else None,
        "sources": {},
        "band_hz": [options.f_min, options.f_max],
        "notes": ([damage] if damage else [])
        + [f"IMU axes: {w}" for w in axis_notes]
        + ([live_note] if live_note else []),
        "axis_warnings": list(axis_notes),
        "damage": damage,
        "window_s": None if window is None else [float(window[0]), float(window[1])],
    }
    for name, analyzer in analyzers.items():
        if len(analyzer.samples) < 16:
            continue
        t, x, r = analyzer.arrays()
        entry = {"samples": int(t.size), "span_s": float(t[-1] - t[0])}
        nyquist = 0.5 / float(np.median(np.diff(np.unique(t)))) if t.size > 1 else math.nan
        analyzer.f_max = min(options.f_max, nyquist)
        entry["band_hz"] = [options.f_min, analyzer.f_max]
        if options.f_max > nyquist:
            note = (
                f"{name}: band {options.f_min:g}-{options.f_max:g} Hz clipped to "
                f"{options.f_min:g}-{nyquist:.2f} Hz, "
                f"the Nyquist frequency of its {2 * nyquist:.1f} Hz samples"
            )
            entry["band_note"] = note
            out["notes"].append(note)
        if analyzer.f_max <= options.f_min:
            out["notes"].append(
                f"{name}: not analysed, the band {options.f_min:g}-{options.f_max:g} Hz lies "
                "above "
                f"its Nyquist frequency {nyquist:.2f} Hz"
            )
            continue
        if name == "drive":
            entry["range_m_s2"] = float(x.max() - x.min())
        else:
            entry.update(
                {
                    "tilt_range_deg": float(np.degrees(x.max() - x.min())),
                    "theta_dot0": rate_at_zero_crossings(t, x, r),
                }
            )
        for signal in ("tilt",) if name == "drive" else ("tilt", "tilt_rate", "tilt_accel"):
            # the bootstrap interval for the number the tables use (the main source's tilt) only:
            # 100 resamples for each of 13 spectra made the analysis 7x a bare read of the bags
            interval = signal == "tilt" and name == next(
                (s for s in MAIN_SOURCES if len(analyzers[s].samples) >= 16), None
            )
            try:
                est = analyzer.estimate(signal, bootstrap=BOOTSTRAP if interval else 0)
            except SpectrumError as err:
                entry[signal] = {"error": str(err)}
                continue
            entry[signal] = {
                "frequency_hz": est.frequency,
                "uncertainty_hz": est.uncertainty,
                "confidence": est.confidence,
                "resolution_hz": est.resolution,
                "at_edge": est.at_edge,
                "clear": clear_swing(est, MIN_SWING_TILT if signal == "tilt" else 0.0),
            }
            if math.isfinite(est.second_frequency):  # two peaks alike: both are the answer
                entry[signal]["peaks_hz"] = [est.frequency, est.second_frequency]
                entry[signal]["second_power_ratio"] = est.second_ratio
            entry.setdefault("spectra", {})[signal] = {"freqs": est.freqs, "power": est.power}
        if name == "kalman" and kalman:
            entry.update(kalman)
            if window is not None:  # the filter ran over the whole bag: its counts are the bag's
                entry["samples"] = int(t.size)
                for key in ("dropped", "gated", "resets", "knocks"):
                    entry[f"{key}_whole_bag"] = entry.pop(key)
        out["sources"][name] = entry
    if not out["sources"]:
        raise BagError(f"bag {path} holds no tilt, state or Imu samples to analyse")
    main = next((s for s in MAIN_SOURCES if s in out["sources"]), None)
    if main is None:
        raise BagError(f"bag {path} holds no tilt, state or Imu samples to analyse")
    out["main_source"] = main
    disagreement = source_disagreement(out["sources"], main)
    if disagreement:
        out["source_disagreement"] = disagreement
        out["notes"].append(f"the sources disagree: {disagreement}")
    td0 = out["sources"][main]["theta_dot0"]
    td0 = td0 if math.isfinite(td0) else 0.0
    if not params.get("plant") and not params.get("controller"):
        # a real vehicle's bag (or one without recorded parameters): nothing is known of its loop
        out["parameters"] = None
        out["loop_margins"] = out["margins"] = out["margins_theta_dot0_zero"] = None
        out["margins_note"] = (
            "the bag records no plant or controller parameters: no margins (they would be "
            "the dicycle's defaults, not this vehicle's)"
        )
        return out
    plant, controller = params.get("plant") or {}, params.get("controller") or {}
    out["parameters"] = {"plant": plant, "controller": controller}
    # the prediction: the loop that ran, at equilibrium (theta_dot0 = 0)
    out["loop_margins"] = loop_dict(loop_margins(plant, controller))
    # beside it, the paper's k4 = 0 quadratic: at equilibrium, and with its frozen-rate heuristic
    out["margins_theta_dot0_zero"] = _margins_dict(margins_for(plant, controller, 0.0))
    out["margins"] = _margins_dict(margins_for(plant, controller, td0))
    f = out["sources"][main].get("tilt", {}).get("frequency_hz", math.nan)
    if f is not None and math.isfinite(f) and f > 0:
        k1 = inverse_region(pendulum_terms(plant), f, td0, K3_GRID)
        out["inverse_region"] = {
            "swing_hz": f,
            "theta_dot0": td0,
            "k3_prime": K3_GRID.tolist(),
            "k1_prime": [None if not math.isfinite(v) else float(v) for v in k1],
        }
    return out


def _counts(k) -> str:
    """gated / knocks / dropped of a Kalman block; a window's are its whole bag's, and say so."""
    if "gated_whole_bag" in k:
        return (
            f"{k['gated_whole_bag']} / {k['knocks_whole_bag']} / {k['dropped_whole_bag']} "
            "(whole bag)"
        )
    return f"{k.get('gated', 0)} / {k.get('knocks', 0)} / {k.get('dropped', 0)}"


def _clear_hz(entry, signal="tilt"):
    e = entry.get(signal) or {}
    return e["frequency_hz"] if e.get("clear") else None


def source_disagreement(sources: dict, main: str) -> str | None:
    """For an Imu-only bag: the frequencies of the Kalman tilt, the accelerometer tilt and the
    gyro rate when any two clear ones differ by more than DISAGREE (or two bins), else None."""
    if main not in ("kalman", "imu"):
        return None
    found = {}
    if "kalman" in sources:
        found["Kalman tilt"] = _clear_hz(sources["kalman"])
        found["gyro rate"] = _clear_hz(sources["kalman"], "tilt_rate")
    if "imu" in sources:
        found["accelerometer tilt"] = _clear_hz(sources["imu"])
    clear = {k: v for k, v in found.items() if v is not None}
    if len(clear) < 2:
        return None
    res = max(
        (sources[s].get("tilt") or {}).get("resolution_hz", 0.0)
        for s in ("kalman", "imu")
        if s in sources
    )
    lo, hi = min(clear.values()), max(clear.values())
    if hi - lo <= max(DISAGREE * hi, 2.0 * res):
        return None
    return ", ".join(f"{k} {v:.3f} Hz" for k, v in clear.items())


def swing_text(run: dict, unit: str = "") -> str:
    """The main source's clear frequency ("no swing" else), both of two alike peaks, and a
    word when the sources disagree: the runs table's and the terminal's swing."""
    t = run["sources"][run["main_source"]].get("tilt", {})
    if not t.get("clear"):
        return "no swing"
    peaks = t.get("peaks_hz") or [t["frequency_hz"]]
    text = " and ".join(f"{f:.3f}" for f in peaks) + unit
    if run.get("source_disagreement"):
        text += f" (sources disagree: {run['source_disagreement']})"
    return text


def _margins_dict(m) -> dict:
    d = {
        k: getattr(m, k)
        for k in (
            "k1_prime",
            "k3_prime",
            "theta_dot0",
            "stiffness",
            "stable",
            "natural_frequency",
            "damping_ratio",
            "resonant",
            "resonant_frequency",
            "resonant_peak_gain",
            "k1_bound_corrected",
            "k1_bound_printed",
            "k3_bound_corrected",
            "k3_bound_printed",
            "printed_eq26_holds",
            "corrected_eq26_holds",
        )
    }
    d["poles"] = [[float(p.real), float(p.imag)] for p in m.poles]
    d["verdicts"] = verdicts(m)
    return {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in d.items()}


def verdicts(m) -> list:
    """Plain statements where a printed condition contradicts the eigenvalues."""
    out = []
    printed_29_safe = m.k1_prime <= m.k1_bound_printed
    if printed_29_safe and not m.stable:
        out.append(
            f"eq 29 as printed calls k1' = {m.k1_prime:.1f} <= {m.k1_bound_printed:.1f} N·m/rad "
            "safe; "
            "the closed loop is UNSTABLE there (a pole in the right half plane). Corrected: "
            "stable iff "
            f"k1' > {m.k1_bound_corrected:.1f} N·m/rad."
        )
    elif not printed_29_safe and m.stable:
        out.append(
            f"eq 29 as printed calls k1' = {m.k1_prime:.1f} > {m.k1_bound_printed:.1f} N·m/rad "
            "unsafe; "
            "the closed loop is stable (the corrected reading: this is the stable side)."
        )
    if math.isnan(m.k3_bound_printed):
        out.append(
            "eq 30 as printed has a negative radicand here (it divides where the derivation "
            "adds): no "
            f"bound. Corrected: no resonant peak iff k3' >= {m.k3_bound_corrected:.1f} N·m·s/rad."
        )
    if m.printed_eq26_holds != m.corrected_eq26_holds:
        out.append(
            f"eq 26 as printed says {'' if m.printed_eq26_holds else 'not '}met; the corrected "
            f"condition K > 0 is {'' if m.corrected_eq26_holds else 'not '}met."
        )
    return out


def counts_in_averages(run: dict, include_failed: bool = False) -> bool:
    """A run enters the swing-frequency averages when it ended balanced; a run of another
    verdict (fell, safe-stopped, stalled, a node died) only with include_failed. A bag with no
    recorded verdict (a real vehicle's, or one older than verdicts) counts: there is nothing
    to say it failed."""
    return include_failed or run.get("verdict") in (None, "balanced")


def plain_bags(folder: Path) -> list:
    """The bags directly in a folder without an index: rosbag2 folders and rosbag1 files."""
    return sorted(
        [p for p in folder.iterdir() if (p / "metadata.yaml").exists()]
        + [p for p in folder.iterdir() if p.is_file() and p.suffix == ".bag"]
    )


def _no_progress(items, total):
    return items


def analyse_protocol(
    folder,
    out_dir,
    typestore=None,
    figures: bool = True,
    include_failed: bool = False,
    options=DEFAULT_OPTIONS,
    progress=_no_progress,
) -> dict:
    """A protocol folder (index.jsonl + bags), a folder of plain bags, or one bag -> report
    folder: report.json, report.md, figures. Runs that did not end balanced are flagged, and left
    out of the averages unless include_failed. progress(items, total) wraps the loop over the
    bags (scripts/analyse.py: a tqdm bar with its ETA)."""
    folder, out_dir = Path(folder), Path(out_dir)
    index = folder / "index.jsonl"
    if (folder / "metadata.yaml").exists() or folder.is_file():  # one bag
        return write_report(
            analyse_runs(folder, typestore, options), [], out_dir, figures, include_failed
        )
    if not folder.is_dir():
        raise BagError(f"{folder} does not exist")
    if not index.exists():
        bags = plain_bags(folder)
        loose = sorted(p.name for p in folder.iterdir() if p.suffix in (".mcap", ".db3"))
        if not bags and loose:  # a bag folder whose writer died before metadata.yaml: salvaged
            try:
                return write_report(
                    analyse_runs(folder, typestore, options), [], out_dir, figures, include_failed
                )
            except BagError as err:
                raise BagError(
                    f"{folder}: a bag folder without metadata.yaml (holds {', '.join(loose)}) "
                    "that "
                    f"cannot be salvaged: {err}"
                ) from err
        if not bags:
            raise BagError(
                f"{folder} holds no bag (rosbag2 folders with metadata.yaml, .bag files) and no "
                "index.jsonl"
            )
        runs, errors = [], []
        for bag in progress(bags, len(bags)):
            try:
                runs += analyse_runs(bag, typestore, options)
            except BagError as err:
                errors.append({"bag": str(bag), "error": str(err)})
        if not runs:
            raise BagError(f"no readable bag in {folder}")
        return write_report(runs, errors, out_dir, figures, include_failed)
    typestore = typestore or dicycle_typestore()
    entries = [
        json.loads(line) for line in index.read_text(encoding="utf-8").splitlines() if line.strip()
    ]
    runs, errors = [], []
    ordered = sorted(entries, key=lambda e: (e["subject"], e["condition"], e.get("repeat", 0)))
    for e in progress(ordered, len(ordered)):
        if not e.get("bag"):
            errors.append({"run": e, "error": "no bag"})
            continue
        try:
            found = analyse_runs(folder / e["bag"], typestore, options)
        except BagError as err:
            errors.append({"bag": e["bag"], "error": str(err)})
            continue
        verdict = (e.get("outcome") or {}).get("verdict")
        for run in found:
            if run["verdict"] is None and verdict:  # the index knows when the bag does not
                run["verdict"], run["verdict_line"] = verdict, e["outcome"].get("verdict_line")
            runs.append(run)
    if not runs:
        raise BagError(f"no readable bag in {folder}")
    return write_report(runs, errors, out_dir, figures, include_failed)


def swing_cells(runs, include_failed: bool = False) -> dict:
    """{condition: {subject: cell}} of the main source's tilt swing frequency [Hz]: the mean and
    sd over the repeats that count (ended balanced, unless include_failed, and show a clear
    swing), with how many runs there were, ended balanced, and showed no clear swing."""
    cells = {}
    for r in runs:
        cond, subj = r["scenario"] or "(no scenario)", r["subject"] or "-"
        if r.get("window_s"):  # a window of a bag is its own cell, not a repeat
            subj += f" [{r['window_s'][0]:g}-{r['window_s'][1]:g} s]"
        c = cells.setdefault(cond, {}).setdefault(
            subj, {"runs": 0, "balanced": 0, "no_clear_swing": 0, "values": []}
        )
        c["runs"] += 1
        c["balanced"] += r.get("verdict") in (None, "balanced")
        tilt = r["sources"][r["main_source"]].get("tilt", {})
        if not tilt.get("clear", False):
            c["no_clear_swing"] += 1
        elif counts_in_averages(r, include_failed):
            c["values"].append(tilt["frequency_hz"])
    for row in cells.values():
        for c in row.values():
            v = np.asarray(c.pop("values"), dtype=float)
            c["n"] = int(v.size)
            c["mean_hz"] = float(v.mean()) if v.size else None
            c["sd_hz"] = float(v.std(ddof=1)) if v.size > 1 else None
    return {k: dict(sorted(v.items())) for k, v in sorted(cells.items())}


def swing_table(runs, include_failed: bool = False) -> dict:
    """{condition: {subject: mean swing frequency [Hz]}} of the cells that have a value."""
    return {
        cond: {s: c["mean_hz"] for s, c in row.items() if c["mean_hz"] is not None}
        for cond, row in swing_cells(runs, include_failed).items()
    }


def paper_band(condition: str):
    """The paper's measured swing frequency for a condition [Hz] (low, high), None if it gives
    none."""
    if "bump" in condition:
        return PAPER["bump"]
    return PAPER["rapid_stop"] if condition == "rapid_stop" else None


def write_report(runs, errors, out_dir, figures=True, include_failed=False) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    table = swing_table(runs, include_failed)
    flagged = [r["bag"] for r in runs if not counts_in_averages(r)]
    report = {
        "runs": runs,
        "errors": errors,
        "swing_frequency_table_hz": table,
        "paper_hz": PAPER,
        "swing_cells": swing_cells(runs, include_failed),
        "not_balanced": flagged,
        "averages_include_failed": include_failed,
        "min_confidence": MIN_CONFIDENCE,
    }
    if figures:
        from .figures import all_figures

        counted = [r for r in runs if counts_in_averages(r)]
        params = runs[0].get("parameters") if runs else None
        sweeps = {}
        if params:
            sweeps = {
                "bounds": bound_sweeps(params.get("plant"), params.get("controller")),
                "responses": response_sweeps(params.get("plant"), params.get("controller")),
            }
        report["figures"] = all_figures(runs, out_dir, counted, **sweeps)
    for r in runs:  # spectra go to the figures, not the JSON
        for src in r["sources"].values():
            src.pop("spectra", None)
    (out_dir / "report.json").write_text(
        json.dumps(report, indent=1, default=_json), encoding="utf-8"
    )
    (out_dir / "report.md").write_text(
        markdown(runs, errors, report["swing_cells"], include_failed, report.get("figures", [])),
        encoding="utf-8",
    )
    return report


def _json(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.bool_):
        return bool(v)
    raise TypeError(type(v))


def arithmetic_line(runs) -> str:
    """Which BLAS kernels computed the runs, from their bags (docs/reproducibility.md)."""
    counts = {}
    for r in runs:
        n = r.get("numerics") or {}
        name = (
            f"OpenBLAS kernel {n.get('blas_core')} ({n.get('blas')}, numpy {n.get('numpy')}, "
            f"{n.get('cpu')})"
            if n
            else "not recorded (a real vehicle's bag, or one older than the record)"
        )
        counts[name] = counts.get(name, 0) + 1
    listed = "; ".join(
        f"{name}: {k} run{'s' if k > 1 else ''}" for name, k in sorted(counts.items())
    )
    if len({name for name in counts if not name.startswith("not recorded")}) > 1:
        return (
            f"**The runs were computed with {len(counts)} kinds of arithmetic** ({listed}): runs "
            "of "
            "different BLAS kernels differ in their last digits (docs/reproducibility.md)."
        )
    return f"Arithmetic of the runs: {listed}."


def markdown(runs, errors, cells, include_failed=False, figures=()) -> str:
    lines = ["# Swing frequency and resonance report", "", arithmetic_line(runs), ""]
    failed = [r for r in runs if not counts_in_averages(r)]
    if failed:
        lines += [
            f"**{len(failed)} of {len(runs)} runs did not end balanced** and are "
            f"{'included in' if include_failed else 'left out of'} the averages: "
            + "; ".join(f"{_run_name(r)} ({r['verdict_line'] or r['verdict']})" for r in failed),
            "",
        ]
    sources = sorted({SOURCE_NAMES.get(r["main_source"], r["main_source"]) for r in runs})
    subjects = sorted({s for row in cells.values() for s in row})
    lines += [
        f"## Swing frequency per subject and condition [Hz] (main source: {', '.join(sources)})",
        "",
        "Mean ± sd over the repeats that ended balanced and show a clear swing (a peak inside the "
        "band "
        f"holding at least {MIN_CONFIDENCE:.0%} of its power); in parentheses: repeats averaged / "
        "runs, runs that ended balanced; the paper's "
        "measurement beside.",
        "",
        "| condition | " + " | ".join(subjects) + " | paper |",
        "|---" * (len(subjects) + 2) + "|",
    ]
    for cond, row in cells.items():
        band = paper_band(cond)
        paper = (
            "-"
            if band is None
            else (f"{band[0]:.3f}-{band[1]:.3f}" if band[0] != band[1] else f"{band[0]:.3f}")
        )
        out = []
        for s in subjects:
            c = row.get(s)
            if c is None:
                out.append("-")
                continue
            value = (
                "no clear swing"
                if c["mean_hz"] is None
                else (
                    f"{c['mean_hz']:.3f}"
                    + (f" ± {c['sd_hz']:.3f}" if c["sd_hz"] is not None else "")
                )
            )
            out.append(
                f"{value} ({c['n']}/{c['runs']}, {c['balanced']} bal."
                + (f", {c['no_clear_swing']} unclear" if c["no_clear_swing"] else "")
                + ")"
            )
        lines.append(f"| {cond} | " + " | ".join(out) + f" | {paper} |")
    if figures:
        lines += ["", "## Figures", ""] + [f"- [{Path(f).name}]({Path(f).name})" for f in figures]
    lines += ["", "## Margins of the loop that ran (each run's recorded parameters)", ""]
    known = [r for r in runs if r.get("loop_margins")]
    if not known:
        lines.append(f"- {runs[0].get('margins_note', 'no recorded parameters: no margins')}")
    seen = set()
    for r in known:
        lm = r["loop_margins"]
        key = json.dumps([lm["model"], lm["gains"], lm["rider"], r["subject"]], sort_keys=True)
        if key in seen:
            continue
        seen.add(key)
        sw = lm["swing_mode"]
        g = lm["gains"]
        lines.append(
            f"- subject {r['subject'] or '-'}, {lm['model']} model, {lm['mode']} mode, rider "
            f"{lm['rider']}, "
            f"k1' = {g['k1_prime']:.1f}, k3' = {g['k3_prime']:.1f}, k4' = {g['k4_prime']:.1f}: "
            f"**{lm['verdict']}**"
            + (
                f"; swing mode {sw['damped_frequency_hz']:.3f} Hz damped (natural "
                f"{sw['natural_frequency_hz']:.3f} Hz, "
                f"zeta {sw['damping_ratio']:.3f})"
                if sw
                else "; no oscillatory mode"
            )
            + (
                f"; peak of |theta / tau_human| at {lm['frf_peak_frequency_hz']:.3f} Hz"
                if lm["frf_peak_frequency_hz"] == lm["frf_peak_frequency_hz"]
                else ""
            )
        )
        m, mh = r["margins_theta_dot0_zero"], r["margins"]
        lines.append(
            f"  - the paper's eq 25 (k4 = 0, simplified model), corrected, theta_dot0 = 0: "
            f"{'stable' if m['stable'] else 'UNSTABLE'}, natural {m['natural_frequency']:.3f} Hz, "
            "zeta "
            f"{m['damping_ratio']:.3f}; with the paper's frozen-rate heuristic (theta_dot0 = "
            f"{mh['theta_dot0']:.3f} rad/s from the data): natural {mh['natural_frequency']:.3f} "
            "Hz, zeta "
            f"{mh['damping_ratio']:.3f}"
        )
        lines.append(
            f"  - corrected bounds (k4 = 0): stable iff k1' > {m['k1_bound_corrected']:.1f} "
            "N·m/rad; "
            f"no peak iff k3' >= {m['k3_bound_corrected']:.1f} N·m·s/rad"
        )
        for v in m["verdicts"]:
            lines.append(f"  - **printed vs corrected:** {v}")
    lines += [
        "",
        "## Runs",
        "",
        "A swing is shown only where it is clear (a peak inside the band, not on its edge, "
        f'with at least {MIN_CONFIDENCE:.0%} of the band\'s power); otherwise "no swing".',
        "",
        "| bag | source | IMU axes | band [Hz] | subject | condition | verdict | swing [Hz] | "
        "confidence "
        "| frame tilt range [deg] | rider tilt range [deg] | theta_dot0 [rad/s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        s = r["sources"][r["main_source"]]
        rider = r["sources"].get("rider", {}).get("tilt_range_deg", math.nan)
        t = s.get("tilt", {})
        swing = swing_text(r)
        band = s.get("band_hz") or r.get("band_hz") or [math.nan, math.nan]
        source = SOURCE_NAMES.get(r["main_source"], r["main_source"])
        if r["main_source"] in ("kalman", "imu"):
            source += f" ({r.get('imu_topic')})"
        axes = f"{r['imu_axes']} ({r['imu_axes_from']})" if r.get("imu_axes") else "-"
        lines.append(
            f"| {_run_name(r)} | {source} | {axes} | {band[0]:g}-{band[1]:.2f} | "
            f"{r['subject'] or '-'} | {r['scenario'] or '-'} | "
            f"{r.get('verdict') or 'not recorded'} | "
            f"{swing} | {t.get('confidence', math.nan):.2f} | "
            f"{s['tilt_range_deg']:.2f} | {rider:.2f} | {s['theta_dot0']:.3f} |"
        )
    filtered = [r for r in runs if "kalman" in r["sources"]]
    if filtered:
        lines += [
            "",
            "## The IMU-only Kalman filter on Imu-only bags",
            "",
            "The project's filter (dicycle_estimator.kalman; docs/sensors.md) over each bag's Imu "
            "samples, "
            "beside the accelerometer tilt alone.",
            "",
            "| bag | Kalman tilt range [deg] | accelerometer tilt range [deg] | gyro bias [rad/s] "
            "| "
            "noise from | gated / knocks / dropped |",
            "|---|---|---|---|---|---|",
        ]
        for r in filtered:
            k = r["sources"]["kalman"]
            accel = r["sources"].get("imu", {}).get("tilt_range_deg", math.nan)
            lines.append(
                f"| {_run_name(r)} | {k['tilt_range_deg']:.2f} | {accel:.2f} | "
                f"{k.get('gyro_bias_rad_s', math.nan):+.5f} ± "
                f"{k.get('gyro_bias_std_rad_s', math.nan):.5f} | "
                f"{k.get('noise_from', '-')} | {_counts(k)} |"
            )
    notes = [n for r in runs for n in r.get("notes", [])]
    if notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    if errors:
        lines += ["", "## Not analysed", ""] + [
            f"- {e.get('bag', e.get('run'))}: {e['error']}" for e in errors
        ]
    return "\n".join(lines) + "\n"


def _run_name(run) -> str:
    """The bag's own name (a protocol run's bag folder is <run>/bag, named by its run), and its
    window when it has one."""
    bag = Path(run["bag"])
    name = bag.parent.name if bag.name == "bag" and bag.is_dir() else bag.name
    w = run.get("window_s")
    return name if not w else f"{name} [{w[0]:g}-{w[1]:g} s]"


def scaled_terms(base, com_height=None, own_inertia=None):
    """The pendulum terms with another COM height l [m] (own MOI kept) or own MOI I_p [kg·m^2]."""
    height = base.l if com_height is None else com_height
    own = base.inertia_p - base.m_p * base.l**2 if own_inertia is None else own_inertia
    return type(base)(
        base.a11,
        base.m_p * base.r * height,
        own + base.m_p * height * height,
        base.m_p * GRAVITY * height,
        base.m_p,
        base.r,
        height,
    )


def response_sweeps(plant=None, controller=None):
    """Figs 12-13: resonant peak gain and frequency against the COM height and the MOI (the
    pendulum's own I_p about its COM, scaled; the COM sweep keeps I_p)."""
    base = pendulum_terms(plant)
    k1p, k3p = controller_gains(controller)
    out = {}
    own = base.inertia_p - base.m_p * base.l**2
    f = np.linspace(0.05, 5.0, 2000)
    for name, scales in (
        ("com_height", np.linspace(0.6, 1.4, 41)),
        ("inertia", np.linspace(0.6, 1.4, 41)),
    ):
        peaks, freqs = [], []
        for s in scales:
            t = (
                scaled_terms(base, com_height=base.l * s)
                if name == "com_height"
                else scaled_terms(base, own_inertia=own * s)
            )
            g = response_gain(t, k1p, k3p, f)
            peaks.append(float(g.max()))
            freqs.append(float(f[np.argmax(g)]))
        out[name] = {"scale": scales.tolist(), "peak_gain": peaks, "peak_frequency_hz": freqs}
    return out


def bound_sweeps(plant=None, controller=None):
    """Corrected k1' (stability) and k3' (no resonant peak, at the controller's k1') bounds
    against the COM height, the MOI and the tilting rate theta_dot0 (Figs 11, 14)."""
    base = pendulum_terms(plant)
    k1p, k3p = controller_gains(controller)
    out = {}
    for name, label, xs in (
        ("COM height", "l [m]", np.linspace(0.5, 1.5, 41) * base.l),
        (
            "MOI",
            "I_p about the COM [kg·m^2]",
            np.linspace(0.5, 1.5, 41) * (base.inertia_p - base.m_p * base.l**2),
        ),
        ("tilt rate", "theta_dot0 [rad/s]", np.linspace(0.0, 3.0, 41)),
    ):
        k1b, k3b = [], []
        for x in xs:
            t, td0 = base, 0.0
            if name == "COM height":
                t = scaled_terms(base, com_height=x)
            elif name == "MOI":
                t = scaled_terms(base, own_inertia=x)
            else:
                td0 = x
            m = margins(t, k1p, k3p, td0)
            k1b.append(m.k1_bound_corrected)
            k3b.append(m.k3_bound_corrected)
        out[name] = {"label": label, "x": xs.tolist(), "k1_bound": k1b, "k3_bound": k3b}
    return out
