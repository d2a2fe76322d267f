"""The shared command line of the benchmarks: ``--json`` prints one JSON object."""

from __future__ import annotations

import argparse
import json
from typing import Callable


def main(measure: Callable[[], dict], description: str) -> None:
    """Run ``measure`` and print its figures (one JSON object with ``--json``)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    out = measure()
    print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))
