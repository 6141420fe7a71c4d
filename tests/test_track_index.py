"""The local track index (vpbo.track.index) behind the simulator's fast track test."""


from __future__ import annotations

import numpy as np
import pytest

from helpers_sim import VP
from vpbo.track import load_track
from vpbo.track.index import TrackIndex


@pytest.mark.parametrize("name", ["four_corners", "technical"])
def test_track_shortcut_is_conservative(name: str) -> None:
    track = load_track(name)
    index = TrackIndex(track, VP.length, VP.width)
    rng = np.random.default_rng(11)
    n = 250
    s = rng.uniform(0.0, track.length, n)
    checked = 0
    for si, frac, dpsi in zip(s, rng.uniform(-1.0, 1.0, n), rng.uniform(-0.8, 0.8, n),
                              strict=True):
        w = float(track.width_left(si) if frac > 0 else track.width_right(si))
        d = frac * w
        x, y = (float(a) for a in track.centerline.to_cartesian(si, d))
        psi = float(track.centerline.heading(si)) + dpsi
        seg, s_loc, d_loc = index.locate(x, y, index.index_of(si + rng.uniform(-0.3, 0.3)))
        s_ref, d_ref = track.project(np.array([x, y]), s_hint=si)
        assert abs((s_loc - float(s_ref) + track.length / 2) % track.length
                   - track.length / 2) < 0.05
        assert d_loc == pytest.approx(float(d_ref), abs=0.005)
        if index.surely_inside(seg, d_loc, psi):
            checked += 1
            assert track.footprint_inside(x, y, psi, VP.length, VP.width, s_hint=s_loc)
    assert checked > 30
