"""Sweeps of the nonlinear loop on Dask: thousands of batch-engine runs -> one Parquet dataset.

    python scripts/sweep.py SPEC.yaml --out RESULTS.parquet [--workers N] [--scheduler
    tcp://HOST:PORT]
                            [--flush-rows 25] [--window 8]

SPEC.yaml: subjects, conditions, repeats and a grid or seeded sample over node parameters
(dicycle_batch/sweep.py; config/sweeps/ has examples). Every run is the protocol's experiment
for (subject, condition, repeat) with the spec's values on top, run by the batch engine, bit for
bit what the node graph would run.

Dask distributed: by default a LocalCluster on this machine (one single-threaded worker process
per core, bound to 127.0.0.1, TLS with temporary certificates so that no other process can
submit work, no dashboard unless --dashboard); --scheduler tcp://HOST:PORT uses a running cluster
unchanged (its workers need this workspace: `source scripts/env.sh` before `dask worker`).

RESULTS.parquet is a directory of Parquet parts (pyarrow.parquet.read_table reads it as one
table). A row per run is appended to RESULTS.parquet/_pending.jsonl as it finishes and moved into
a part every --flush-rows rows, so a killed sweep loses no finished row. A rerun skips every row
whose key (a hash of the run's inputs and the code version) is already there. Memory stays
bounded: at most --window runs per worker are in flight, and rows are written as they come.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import resource
import sys
import time
import uuid
from pathlib import Path

import yaml

from dicycle_batch.sweep import BASE_COLUMNS, SpecError, run_key, run_row, runs

from . import experiment
from .outcome import code_version

PENDING = "_pending.jsonl"  # "_": pyarrow skips it when it reads the directory


def schema_for(rows_or_axes):
    """The results schema: the base columns and one column per swept parameter (float64 for
    numbers, string otherwise)."""
    import pyarrow as pa

    fields = [pa.field(name, getattr(pa, kind)()) for name, kind in BASE_COLUMNS]
    for name, sample in rows_or_axes.items():
        numeric = isinstance(sample, (int, float)) and not isinstance(sample, bool)
        fields.append(pa.field(name, pa.float64() if numeric else pa.string()))
    return pa.schema(fields)


class Results:
    """The Parquet dataset of a sweep: done keys, the pending journal, parts written atomically."""

    def __init__(self, path: Path, axes: dict, flush_rows: int):
        self.path = path
        self.path.mkdir(parents=True, exist_ok=True)
        self.schema = schema_for(axes)
        self.flush_rows = flush_rows
        self.buffer = []
        self.done = self._keys_in_parts()
        pending = self._pending_rows()
        fresh = [r for r in pending if r["key"] not in self.done]
        if fresh:  # rows of a sweep that was killed: into a part first
            self._write_part(fresh)
            self.done |= {r["key"] for r in fresh}
        self.journal = open(self.path / PENDING, "w", encoding="utf-8")

    def _keys_in_parts(self) -> set:
        import pyarrow.parquet as pq

        keys = set()
        for part in sorted(self.path.glob("part-*.parquet")):
            keys |= set(pq.read_table(part, columns=["key"]).column("key").to_pylist())
        return keys

    def _pending_rows(self) -> list:
        path = self.path / PENDING
        if not path.exists():
            return []
        rows = []
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                pass  # a line cut by the kill: that run is simply run again
        return rows

    def _write_part(self, rows) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist(
            [{f.name: row.get(f.name) for f in self.schema} for row in rows], schema=self.schema
        )
        name = f"part-{time.strftime('%Y%m%d%H%M%S')}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = self.path / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.path / name)

    def add(self, row: dict) -> None:
        self.journal.write(json.dumps(row, allow_nan=True) + "\n")
        self.journal.flush()
        self.buffer.append(row)
        self.done.add(row["key"])
        if len(self.buffer) >= self.flush_rows:
            self.flush()

    def flush(self) -> None:
        if self.buffer:
            self._write_part(self.buffer)
            self.buffer = []
            self.journal.seek(0)
            self.journal.truncate()
            self.journal.flush()

    def close(self) -> None:
        self.flush()
        self.journal.close()


# Dask's scheduler and workers always start an HTTP server (distributed 2026.8.0: Scheduler and
# Worker call start_http_server whatever the dashboard option); without routes it serves
# nothing (404 on every path), on a random loopback port instead of 8787. Set in the environment
# too, for the worker processes.
NO_HTTP_ROUTES = {
    "DASK_DISTRIBUTED__SCHEDULER__HTTP__ROUTES": "[]",
    "DASK_DISTRIBUTED__WORKER__HTTP__ROUTES": "[]",
}


def local_cluster(workers: int, dashboard: bool = False):
    """A LocalCluster that takes work only from this process: TLS with temporary certificates
    (Dask's Security.temporary: a CA and a key made in memory for this cluster; a client without
    them cannot connect), bound to 127.0.0.1; no dashboard or other HTTP routes unless
    `dashboard` (then at http://127.0.0.1:8787, or the next free port)."""
    import dask
    from dask.distributed import LocalCluster

    quiet = {} if dashboard else NO_HTTP_ROUTES
    os.environ.update(quiet)
    with dask.config.set({"distributed.scheduler.http.routes": []} if quiet else {}):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:8787" if dashboard else None,
            scheduler_kwargs={} if dashboard else {"dashboard_address": "127.0.0.1:0"},
            security=True,
            silence_logs=logging.ERROR,
        )


def client_for(args):
    from dask.distributed import Client

    if args.scheduler:
        return Client(args.scheduler), None
    cluster = local_cluster(args.workers, args.dashboard)
    if args.dashboard:
        print(f"[sweep] Dask dashboard: {cluster.dashboard_link}", flush=True)
    return Client(cluster), cluster


def prepared(inputs: dict, version: str):
    """(key, document or None, seed, error) of one run, built here as graph.py builds it."""
    key = run_key(inputs, version)
    base = {}
    for name, value in inputs["set"].items():
        node, param = name.split(".", 1)
        base.setdefault(node, {})[param] = value
    try:
        doc, seed = experiment.graph_document(
            inputs["subject"], inputs["condition"], inputs["repeat"], inputs["duration"], base
        )
        return key, doc, seed, ""
    except (ValueError, OSError) as err:  # refused as graph.py refuses it: a row with the reason
        seed = experiment.seed_of(inputs["subject"], inputs["condition"], inputs["repeat"])
        return key, None, seed, str(err)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("spec")
    ap.add_argument("--out", required=True, help="results: a Parquet dataset directory")
    ap.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="LocalCluster workers (default: one per core)",
    )
    ap.add_argument(
        "--scheduler", help="tcp://HOST:PORT of a running Dask scheduler instead of a LocalCluster"
    )
    ap.add_argument(
        "--dashboard",
        action="store_true",
        help="serve the LocalCluster's Dask dashboard on 127.0.0.1:8787 (default: none)",
    )
    ap.add_argument("--flush-rows", type=int, default=25)
    ap.add_argument("--window", type=int, default=8, help="runs in flight per worker")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        with open(args.spec, encoding="utf-8") as fh:
            spec = yaml.safe_load(fh)
        inputs = runs(spec)
    except (OSError, yaml.YAMLError, SpecError) as err:
        print(f"sweep: bad spec {args.spec}: {err}", file=sys.stderr)
        return 2
    version = code_version()
    axes = inputs[0]["set"] if inputs else {}
    results = Results(Path(args.out), axes, args.flush_rows)
    todo = [i for i in inputs if run_key(i, version) not in results.done]
    print(
        f"[sweep] {len(inputs)} runs in {args.spec}, {len(inputs) - len(todo)} already in "
        f"{args.out}, "
        f"{len(todo)} to run; code {version}",
        flush=True,
    )
    if not todo:
        results.close()
        return 0
    from dask.distributed import as_completed
    from tqdm import tqdm

    client, cluster = client_for(args)
    workers = max(1, len(client.scheduler_info()["workers"]))
    window = max(1, args.window * workers)
    start = time.monotonic()
    counts = {}
    bar = tqdm(total=len(todo), unit="run", disable=args.no_progress, smoothing=0.1)
    pending = iter(todo)
    try:
        flying = as_completed()
        for job in pending:
            key, doc, seed, err = prepared(job, version)
            flying.add(
                client.submit(
                    run_row, job, doc, key, version, seed, err, key=f"run-{key}", pure=False
                )
            )
            if flying.count() >= window:
                break
        for fut in flying:
            try:
                row = fut.result()
            except Exception as err:  # the worker itself failed (it died, cannot import)
                row = {
                    "key": fut.key.removeprefix("run-"),
                    "verdict": "error",
                    "exit_code": 1,
                    "error": f"{type(err).__name__}: {err}",
                    "code_version": version,
                }
            fut.release()
            results.add(row)
            counts[row["verdict"]] = counts.get(row["verdict"], 0) + 1
            bar.update(1)
            job = next(pending, None)
            if job is not None:
                key, doc, seed, err = prepared(job, version)
                flying.add(
                    client.submit(
                        run_row, job, doc, key, version, seed, err, key=f"run-{key}", pure=False
                    )
                )
    finally:
        bar.close()
        results.close()
        client.close()
        if cluster is not None:
            cluster.close()
    wall = time.monotonic() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(
        f"[sweep] {sum(counts.values())} runs in {wall:.1f} s wall on {workers} workers "
        f"({sum(counts.values()) / wall if wall else math.nan:.1f} runs/s): "
        + ", ".join(f"{n} {v}" for v, n in sorted(counts.items()))
        + f"; results in {args.out}; driver peak RSS {peak_mb:.0f} MB",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
