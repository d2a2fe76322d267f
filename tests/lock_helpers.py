"""A writer's lock held by another thread, for the writer tests."""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path

from halfcar_mj import atomic


@contextlib.contextmanager
def held_by_another_writer(target: Path):
    """The lock of ``target`` held, for the block, by another thread (a thread that holds
    a lock may take it again; any other writer is refused)."""
    got, done = threading.Event(), threading.Event()

    def hold() -> None:
        with atomic.locked(target):
            got.set()
            done.wait(60)

    t = threading.Thread(target=hold)
    t.start()
    assert got.wait(60)
    try:
        yield
    finally:
        done.set()
        t.join()
