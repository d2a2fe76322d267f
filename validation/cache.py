"""Results of the study's run-free computations (the LQ frontier, the H∞ LMIs, the poles,
the road reconstruction, ...) kept on disk between studies, keyed by their inputs and the code.

A value is looked up by a hash of the function's name, its arguments' ``repr``, the
library versions (:func:`halfcar_mj.provenance.library_versions`) and the bytes of every
source, design and model file of the package (:func:`code_hash`): any change to the code,
a committed design or a pinned library computes it anew, so a cached value is always the
value the computation would give now (``tests/test_cache.py`` checks). Where the cache
lives: ``$HALFCAR_MJ_CACHE`` (a directory; ``off`` turns it off), else
``$XDG_CACHE_HOME/halfcar-mj``, else ``~/.cache/halfcar-mj``. A cache that cannot be read
or written is passed by: the value is computed, as without one.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import pickle
import tempfile
from importlib import resources
from pathlib import Path
from typing import Any, Callable

from halfcar_mj.provenance import library_versions

__all__ = ["cached", "cache_dir", "code_hash", "CACHE_ENV"]

#: The environment variable naming the cache directory (``off``: no cache).
CACHE_ENV = "HALFCAR_MJ_CACHE"
#: The packages (and package-data folders) whose files key the cache: pyproject.toml's list.
_PACKAGES = ("halfcar_mj", "halfcar_mj.mjcf", "linear_design", "linear_design.designs", "validation",
             "validation.report", "halfcar_gym")


def cache_dir() -> Path | None:
    """The cache directory, or None where the cache is off."""
    given = os.environ.get(CACHE_ENV)
    if given is not None:
        return None if given.strip().lower() in ("off", "0", "") else Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "halfcar-mj"


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """A hash of every ``.py``, ``.json`` and ``.xml`` file of the installed packages (the
    code, the committed designs, the MJCF car)."""
    h = hashlib.sha1()
    for name in _PACKAGES:
        root = Path(str(resources.files(name)))
        for p in sorted(root.iterdir()):
            if p.suffix in (".py", ".json", ".xml") and p.is_file():
                h.update(f"{name}/{p.name}".encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def _key(fn: Callable, args: tuple, kwargs: dict) -> str:
    text = json.dumps([fn.__module__, fn.__qualname__, repr(args), repr(sorted(kwargs.items())), code_hash(),
                       library_versions()], sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()


def cached(fn: Callable, *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)``, from the cache where it holds this call's value (see the
    module doc), else computed and kept there."""
    d = cache_dir()
    if d is None:
        return fn(*args, **kwargs)
    path = d / f"{fn.__qualname__}-{_key(fn, args, kwargs)}.pkl"
    try:
        with path.open("rb") as fh:
            return pickle.load(fh)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError):
        pass  # not there yet, or unreadable: computed below
    value = fn(*args, **kwargs)
    try:
        d.mkdir(parents=True, exist_ok=True)
        # Written beside its place and renamed: a reader sees the whole value or none.
        with tempfile.NamedTemporaryFile(dir=d, prefix=".tmp-", delete=False) as fh:
            pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(fh.name, path)
    except OSError:
        pass
    return value
