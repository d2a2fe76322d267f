"""Where the study's pieces run: here, when their result is asked for, or on a Dask cluster.

The study is a few thousand runs and a few dozen pieces of other work (the tables that
need no run, the LQ frontier, the figures). Without a client each piece runs in this
process at the moment its result is first asked for, so the serial study computes in
the order it always did. With a Dask ``distributed.Client`` every piece starts as soon
as it is submitted, so the workers go on with the runs and tables while this process
waits for the runs that the frontier and the figures need: nothing waits for a piece
that could already have run.

A figure drawn on a worker is drawn into the worker's own temporary directory and comes
back as its file's bytes (the workers of a real cluster share no disk with the client),
which are then written where the serial study writes it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any, Callable

__all__ = ["Later", "Work", "drawn"]


class Later:
    """A piece of work run here when its result is first asked for (then kept)."""

    _NOT_YET = object()

    def __init__(self, fn: Callable, args: tuple, kwargs: dict) -> None:
        self._call = (fn, args, kwargs)
        self._value: Any = self._NOT_YET

    def result(self) -> Any:
        if self._value is self._NOT_YET:
            fn, args, kwargs = self._call
            self._call = None  # the arguments (series, say) are not held past the call
            self._value = fn(*args, **kwargs)
        return self._value


class _Drawn:
    """A figure drawn on a worker: its result, once its files are written into ``fig_dir``."""

    def __init__(self, future, fig_dir: Path) -> None:
        self._future, self._dir = future, fig_dir
        self._value: Any = Later._NOT_YET

    def result(self) -> Any:
        if self._value is Later._NOT_YET:
            value, files = self._future.result()
            self._dir.mkdir(parents=True, exist_ok=True)
            for name, data in files.items():
                (self._dir / name).write_bytes(data)
            self._value = value
        return self._value


def drawn(fn: Callable, file_name: str, *args, **kwargs) -> tuple[Any, dict[str, bytes]]:
    """``fn(*args, path=<a temporary directory>/file_name, **kwargs)`` and the bytes of
    every file it wrote there, by name (a figure drawn on a worker)."""
    with tempfile.TemporaryDirectory(prefix="halfcar-fig-") as tmp:
        value = fn(*args, path=Path(tmp) / file_name, **kwargs)
        files = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}
    return value, files


class Work:
    """Submits the study's pieces: to ``client`` (a Dask ``distributed.Client``), or, with
    None, as :class:`Later` pieces of this process.

    ``priority`` (client only): Dask runs a higher priority first among the pieces that
    are ready; the study raises the pieces its last steps wait for (the frontier, the
    figures) above the runs still queued.
    """

    def __init__(self, client: Any = None) -> None:
        self.client = client

    def submit(self, fn: Callable, *args, priority: int = 0, **kwargs):
        """``fn(*args, **kwargs)``, as something with ``result()``."""
        if self.client is None:
            return Later(fn, args, kwargs)
        return self.client.submit(fn, *args, pure=False, priority=priority, **kwargs)

    def figure(self, fn: Callable, path: Path, *args, priority: int = 1, **kwargs):
        """``fn(*args, path=path, **kwargs)`` (a figure function), as something with
        ``result()``; on a client the file is drawn on a worker and written at ``path``
        when the result is asked for."""
        path = Path(path)
        if self.client is None:
            return Later(fn, args, {"path": path, **kwargs})
        # The series a figure draws go to the cluster as data of their own, not inside the
        # task (the PSD figure's are ~17 MB in the full study).
        args = tuple(self.client.scatter(list(args), hash=False)) if args else ()
        return _Drawn(self.submit(drawn, fn, path.name, *args, priority=priority, **kwargs), path.parent)
