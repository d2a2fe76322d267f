"""Peak memory of a run and of ``inspect`` against the run's length, as ratios.

``python benchmarks/memory.py --json`` runs ``halfcar-mj simulate`` (the committed
lqr-ga design with its Kalman filter, iso:C, contact tires) for 60 s, 900 s and
3600 s at 40 km/h, and the largest run a run configuration allows (3600 s at
100 km/h: 100 km of road, ``validation.experiment.MAX_ROAD_SAMPLES``), each in its own
process, then ``halfcar-mj inspect`` on each log, and prints::

    {"simulate_peak_mb": {"60": .., "900": .., "3600": ..}, "simulate_ratio_900_to_60": ..,
     "simulate_ratio_3600_to_60": .., "largest_run_peak_mb": .., "inspect_peak_mb": {...},
     "inspect_ratio_3600_to_60": .., "wall_s": {...}}

Peak memory is the process's maximum resident set size (``wait4``'s ``ru_maxrss``).
Targets: ratios <= 1.3, every run <= 400 MB. The series are streamed to the files block
by block and a long run's full-record metric columns wait in a temporary file
(``halfcar_mj.metrics.SPILL_TICKS``); what still grows with the length is the road
itself: the profile, MuJoCo's heightfield and its copy attached to the log.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = [sys.executable, "-m", "validation"]


def _peak_mb(argv: list[str]) -> tuple[float, float]:
    """(peak RSS [MB], wall [s]) of one command in its own process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {proc.stderr.read().decode()[-500:]}")
    return usage.ru_maxrss / 1024.0, wall


def measure(durations: tuple[int, ...] = (60, 900, 3600)) -> dict:
    out: dict = {"simulate_peak_mb": {}, "inspect_peak_mb": {}, "wall_s": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for d in durations:
            run = Path(tmp) / f"run_{d}"
            mb, wall = _peak_mb(CLI + ["simulate", "--out", str(run), "--controller", "lqr-ga", "--road", "iso:C",
                                       "--duration", str(d)])
            out["simulate_peak_mb"][str(d)], out["wall_s"][f"simulate_{d}"] = mb, wall
            mb, wall = _peak_mb(CLI + ["inspect", str(run / "run.mcap")])
            out["inspect_peak_mb"][str(d)], out["wall_s"][f"inspect_{d}"] = mb, wall
        big = Path(tmp) / "largest"
        mb, wall = _peak_mb(CLI + ["simulate", "--out", str(big), "--controller", "lqr-ga", "--road", "iso:C",
                                   "--duration", "3600", "--speed", "100"])
        out["largest_run_peak_mb"], out["wall_s"]["largest"] = mb, wall
    s, i = out["simulate_peak_mb"], out["inspect_peak_mb"]
    first, last = str(durations[0]), str(durations[-1])
    for d in durations[1:]:
        out[f"simulate_ratio_{d}_to_{first}"] = s[str(d)] / s[first]
    out[f"inspect_ratio_{last}_to_{first}"] = i[last] / i[first]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    res = measure()
    print(json.dumps(res) if args.json else "\n".join(f"{k}: {v}" for k, v in res.items()))


if __name__ == "__main__":
    main()
