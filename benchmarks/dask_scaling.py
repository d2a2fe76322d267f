"""The validation study on a Dask LocalCluster of 1 and of 2 workers: wall times and speed-up.

``python benchmarks/dask_scaling.py --json [--mode quick|tiny]`` prints::

    {"mode": .., "wall_1_worker_s": .., "wall_2_workers_s": .., "speedup": .., "tables_equal": ..}

The cluster is the one ``validate --workers N`` starts (:func:`validation.cluster.local`:
single-threaded processes, one BLAS thread each, Dask's housekeeping quieter); the study
runs into a temporary directory with ``client=`` (:func:`validation.study.run_study`).
``tables_equal``: the two runs' results (every run record, the sweep, events and
sensor tables) are identical. Cluster start-up is not timed.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from validation import cluster, study


def _tables(res: dict) -> list:
    return [res["runs"], res["sweep"], res["events"], res["sensor_sensitivity"]]


def measure(mode: str) -> dict:
    walls, tables = {}, {}
    for n in (1, 2):
        with cluster.local(n) as client, tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = study.run_study(os.path.join(tmp, "study"), mode, client=client)
            walls[n] = time.perf_counter() - t0
            tables[n] = json.dumps(_tables(res), sort_keys=True, default=str)
    return {"mode": mode, "wall_1_worker_s": walls[1], "wall_2_workers_s": walls[2], "speedup": walls[1] / walls[2],
            "tables_equal": tables[1] == tables[2]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--mode", default="quick", choices=("quick", "tiny"))
    args = ap.parse_args()
    out = measure(args.mode)
    print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
