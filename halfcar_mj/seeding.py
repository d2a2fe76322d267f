"""A run's random streams: one ``numpy.random.SeedSequence(seed)``, one child per source.

Every source of randomness of a run draws from its own child of the run's seed, made
with a fixed spawn key, so that changing how much one source draws (a longer road, a
second sensor channel, a bias walk switched on) never changes what another draws:

===============  =========  ==========================================================
source           spawn key  what it draws
===============  =========  ==========================================================
``road``         ``(0,)``   a random road's phases or shape-filter innovations
                            (:func:`halfcar_mj.road.profile`; a ``seed=N`` inside the
                            road spec replaces the run's seed for this stream alone)
``sensor_noise`` ``(1,)``   the white noise added to the readings every tick
                            (:class:`halfcar_mj.loop.NoiseStream`)
``sensor_chain`` ``(2,)``   the imperfect sensors' initial bias and bias walk
                            (:class:`halfcar_mj.sensors.SensorChain`)
===============  =========  ==========================================================

``SeedSequence(seed, spawn_key=(k,))`` is exactly the ``k``-th child that
``SeedSequence(seed).spawn`` hands out, so the keys are NumPy's own spawning made
explicit: a new source takes the next key and leaves the existing streams as they are.
Randomness that belongs to a study rather than to a run (a genetic algorithm's
``--seed``, a Monte Carlo sweep's ``sample_seed``) keeps its own seed.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ROAD", "SENSOR_NOISE", "SENSOR_CHAIN", "SOURCES", "stream"]

#: Spawn keys of the run's sources (see the module docstring). Fixed: renumbering one
#: would change every committed result that draws from it.
ROAD: int = 0
SENSOR_NOISE: int = 1
SENSOR_CHAIN: int = 2

#: Source name -> spawn key, as ``summary.json`` and docs/conventions.md name them.
SOURCES: dict[str, int] = {"road": ROAD, "sensor_noise": SENSOR_NOISE, "sensor_chain": SENSOR_CHAIN}


def stream(seed: int, source: int) -> np.random.Generator:
    """The generator of one source (:data:`ROAD`, :data:`SENSOR_NOISE`, :data:`SENSOR_CHAIN`)
    of the run seeded ``seed`` (>= 0, validated by the caller): PCG64 on
    ``SeedSequence(seed, spawn_key=(source,))``, the same bits on every machine.
    """
    if source not in SOURCES.values():
        raise ValueError(f"source {source!r}: one of {sorted(SOURCES.values())} (halfcar_mj.seeding)")
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(source),)))
