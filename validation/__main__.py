"""``python -m validation --out DIR [--quick|--tiny]``: the study without the console script."""

from __future__ import annotations

import argparse
import sys

from validation.study import cli_validate, run_study


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation")
    p.add_argument("--out", required=True)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true")
    g.add_argument("--tiny", action="store_true")
    a = p.parse_args(argv)
    if a.tiny:
        run_study(a.out, "tiny")
        print(f"wrote {a.out}/report.md (tiny)")
        return 0
    return cli_validate(a.out, quick=a.quick)


if __name__ == "__main__":
    sys.exit(main())
