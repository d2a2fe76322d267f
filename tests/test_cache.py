"""The study's disk cache of run-free computations (validation.cache)."""

from __future__ import annotations

import pickle

from validation import cache, study
from linear_design import frontier
from halfcar_mj.params import named

CALLS = []


def _counted(x, *, scale=1.0):
    CALLS.append(x)
    return {"x": x * scale}


def test_a_cached_value_is_the_computed_one_and_keys_on_every_input(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    CALLS.clear()
    assert cache.cached(_counted, 2, scale=3.0) == {"x": 6.0}
    assert cache.cached(_counted, 2, scale=3.0) == {"x": 6.0} and CALLS == [2]  # the second from disk
    assert cache.cached(_counted, 2, scale=4.0) == {"x": 8.0} and CALLS == [2, 2]  # another input: computed
    assert len(list(tmp_path.glob("_counted-*.pkl"))) == 2
    # The code is part of the key: another code hash computes anew.
    monkeypatch.setattr(cache, "code_hash", lambda: "other code")
    assert cache.cached(_counted, 2, scale=3.0) == {"x": 6.0} and CALLS == [2, 2, 2]


def test_the_cache_can_be_off_and_a_broken_entry_is_computed_again(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, "off")
    assert cache.cache_dir() is None
    CALLS.clear()
    cache.cached(_counted, 1)
    cache.cached(_counted, 1)
    assert CALLS == [1, 1] and not list(tmp_path.iterdir())
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    cache.cached(_counted, 5)
    (entry,) = tmp_path.glob("_counted-*.pkl")
    entry.write_bytes(b"not a pickle")
    assert cache.cached(_counted, 5) == {"x": 5.0} and CALLS[-2:] == [5, 5]
    assert pickle.loads(entry.read_bytes()) == {"x": 5.0}


def test_the_studys_cached_tables_equal_their_computation(tmp_path, monkeypatch):
    # What the study takes from the cache is what it would compute: the poles table and a
    # coarse frontier, through the cache (written, then read) and computed directly.
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    kw = dict(speed_mps=study.SPEED_MPS, road_class="B", fine=False, step=1.5, refine=0)
    for fn, args, kwargs in ((study.poles_table, (), {}), (frontier.study, (named("thesis_code"),), kw)):
        direct = fn(*args, **kwargs)
        assert cache.cached(fn, *args, **kwargs) == direct
        assert cache.cached(fn, *args, **kwargs) == direct  # from disk
    assert len(list(tmp_path.glob("*.pkl"))) == 2
