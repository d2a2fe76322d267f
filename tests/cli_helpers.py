"""The command line run in process, its one-line refusals, and a directory's contents:
what the bad-input, physical-exit, writer and CLI tests all check the same way."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from validation.cli import main


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """``halfcar-mj ARGV`` in this process: its status, stdout and stderr."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_one_line(rc: int, err: str, needle: str, *, status: int = 2, prefix: str = "halfcar-mj: error:") -> None:
    """Status ``status``, exactly one stderr line starting ``prefix`` and holding ``needle``, no traceback."""
    lines = err.strip().splitlines()
    assert rc == status, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(prefix), lines[0]
    assert needle in lines[0], lines[0]


def tree(d: Path) -> dict[str, bytes | str | None]:
    """What ``d`` holds: file bytes, None for a directory, a link as its target (a link to
    itself cannot be read), a FIFO as ``"fifo"`` (never opened: opening one blocks)."""
    out: dict[str, bytes | str | None] = {}
    for p in sorted(d.rglob("*")):
        mode = p.lstat().st_mode
        out[str(p.relative_to(d))] = (f"-> {os.readlink(p)}" if stat.S_ISLNK(mode) else None if stat.S_ISDIR(mode)
                                      else "fifo" if stat.S_ISFIFO(mode) else p.read_bytes())
    return out


def fresh_python(code: str, *, timeout: float = 300) -> list[str]:
    """The lines ``code`` prints in a fresh interpreter (nothing imported yet); its failure fails the test."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr
    return r.stdout.splitlines()
