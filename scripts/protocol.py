#!/usr/bin/env python3
"""The paper's whole protocol: 7 subjects x 5 conditions x 3 repeats = 105 experiments -> bags.

    python scripts/protocol.py [--out runs/protocol] [--jobs 2] [--subjects ABCDEFG]
                               [--conditions forward_flat,...] [--repeats 3] [--duration S]
                               [--storage mcap] [--processes] [--engine graph|batch]

Runs `jobs` experiments at a time (both cores), each in its own ROS domain, in lockstep, one
process per experiment by default (--processes: one process per node). --engine batch runs the
same cores without DDS (dicycle_batch.engine, bit for bit the graph's runs) in `jobs` worker
processes that stay up for the whole protocol. Prints a progress line
per finished run, and writes <out>/index.jsonl (one entry per run: subject, condition, seed,
parameters, outcome, as it finishes) and <out>/index.csv at the end.
"""
from __future__ import annotations

import workspace_env  # noqa: F401,I001  (runs this script in the workspace's environment)

import argparse
import csv
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import experiment  # noqa: E402

ROOT = experiment.ROOT
RUNS = workspace_env.RUNS


def warm_worker() -> None:
    """A batch worker loads the engine (and numba's cached machine code) once, not per run."""
    import dicycle_batch.engine  # noqa: F401


def batch_run(job, out, duration, storage) -> dict:
    return experiment.run(*job, out, duration, storage, engine="batch", in_process=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=os.path.join(RUNS, time.strftime("%Y%m%d-%H%M%S") + "-protocol"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--subjects", default="".join(experiment.SUBJECTS))
    parser.add_argument("--conditions", default=",".join(experiment.CONDITIONS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float)
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--processes", action="store_true", help="one process per node instead of one per run")
    parser.add_argument("--engine", choices=("graph", "batch"), default="graph",
                        help="graph (default, the reference) or batch (the same cores in one process, bit for bit)")
    parser.add_argument("--domain-base", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "10")))
    args = parser.parse_args(argv)

    conditions = [c for c in args.conditions.split(",") if c]
    runs = [(s, c, r) for s in args.subjects for c in conditions for r in range(1, args.repeats + 1)]
    for s, c, r in runs:
        experiment.overrides(s, c, r)         # validate everything before starting
    os.makedirs(args.out, exist_ok=True)
    index_path = os.path.join(args.out, "index.jsonl")
    free_domains = [1 + (args.domain_base + k * 7) % 100 for k in range(args.jobs)]
    start = time.monotonic()
    entries = []

    def one(job):
        domain = free_domains.pop()
        try:
            env = dict(os.environ, ROS_DOMAIN_ID=str(domain))        # graph.py keeps DDS local
            return experiment.run(*job, args.out, args.duration, args.storage, not args.processes, env,
                                  engine=args.engine)
        finally:
            free_domains.append(domain)

    print(f"[protocol] {len(runs)} runs, {args.jobs} at a time, output {args.out}"
          f"{', batch engine in ' + str(args.jobs) + ' reused processes' if args.engine == 'batch' else ''}", flush=True)
    pool = (ProcessPoolExecutor(max_workers=args.jobs, initializer=warm_worker) if args.engine == "batch"
            else ThreadPoolExecutor(max_workers=args.jobs))
    with pool, open(index_path, "a", encoding="utf-8") as index:
        futures = ({pool.submit(batch_run, job, args.out, args.duration, args.storage): job for job in runs}
                   if args.engine == "batch" else {pool.submit(one, job): job for job in runs})
        for done, fut in enumerate(as_completed(futures), 1):
            s, c, r = futures[fut]
            try:
                entry = fut.result()
            except Exception as err:     # a run that could not even start is an index entry too
                entry = {"subject": s, "condition": c, "repeat": r, "outcome": {"completed": False,
                                                                               "error": str(err)}}
            entries.append(entry)
            index.write(json.dumps(entry) + "\n")
            index.flush()
            elapsed = time.monotonic() - start
            eta = elapsed / done * (len(runs) - done)
            o = entry["outcome"]
            status = o.get("verdict") or "FAILED"
            print(f"[protocol] {done:3d}/{len(runs)} {s} {c:<13} r{r} {status:<12} "
                  f"peak tilt {o.get('peak_abs_pitch_deg', float('nan')):5.2f} deg  "
                  f"elapsed {elapsed:6.0f} s  eta {eta:5.0f} s", flush=True)
    with open(os.path.join(args.out, "index.csv"), "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["subject", "condition", "repeat", "seed", "bag", "verdict", "exit_code", "peak_abs_pitch_deg",
                    "peak_speed_m_s", "wall_time_s"])
        for e in sorted(entries, key=lambda e: (e["subject"], e["condition"], e["repeat"])):
            o = e["outcome"]
            w.writerow([e["subject"], e["condition"], e["repeat"], e.get("seed"), e.get("bag"), o.get("verdict"),
                        o.get("exit_code"), o.get("peak_abs_pitch_deg"), o.get("peak_speed_m_s"), e.get("wall_time_s")])
    failed = sum(not e["outcome"].get("completed") for e in entries)
    print(f"[protocol] {len(runs)} runs in {time.monotonic() - start:.0f} s wall, {failed} not balanced; "
          f"index {index_path}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
