"""The study's figures: an overlay drawn on the thread's one figure is the figure built for it."""

from __future__ import annotations

import numpy as np


def test_an_overlay_has_the_bytes_of_a_figure_built_for_it_alone(tmp_path):
    # figures.overlay draws every overlay on its thread's one figure (_overlay_canvas).
    # Whatever was drawn on it before, the file must be the one a fresh figure gives:
    # pairs of other amplitudes, signs and lengths, each drawn after another.
    from types import SimpleNamespace

    from validation import figures

    rng = np.random.default_rng(5)

    def pair(n, scale):
        t = np.arange(n) * 0.01
        return tuple(SimpleNamespace(t=t, x=rng.standard_normal((n, 8)) * scale, sma=rng.standard_normal(n) * scale,
                                     u=rng.standard_normal(n) * 2000.0 * scale) for _ in range(2))

    pairs = {"a": pair(400, 1.0), "b": pair(300, 40.0), "c": pair(150, -1e-3)}
    fresh = {}
    for k, (lin, mj) in pairs.items():
        figures._OVERLAY.canvas = None  # a new figure for this pair alone
        figures.overlay(k, lin, mj, tmp_path / f"fresh_{k}.png", "iso:B")
        fresh[k] = (tmp_path / f"fresh_{k}.png").read_bytes()
    assert len(set(fresh.values())) == len(fresh)
    for k in "abc":  # each on the figure the one before left (first: the one built for c)
        figures.overlay(k, *pairs[k], tmp_path / "again.png", "iso:B")
        assert (tmp_path / "again.png").read_bytes() == fresh[k], k
    # the figure keeps no series once its file is written
    assert all(len(line.get_xdata()) == 0 for group in figures._OVERLAY.canvas[2] for line in group)
