"""The band extremisation's guard against local optima (regions.one_step._extremise): what its
discovery finds decides how far its solutions are carried."""

from __future__ import annotations

import numpy as np
from gaitsynth.regions.one_step import _Candidates, _discovery_rows, _extremise


class _Recorder:
    """A boundary problem in w = (v, u), min u, whose solutions are u = v² (batches cannot solve
    v = 0; single solves can, and give ``alone_gain`` less where v equals ``better_at``);
    records the rows of every solve after the discovery's."""

    def __init__(self, better_at: float | None = None, alone_gain: float = 0.0) -> None:
        self.dim = 2
        self.better_at, self.gain = better_at, alone_gain
        self.after_discovery: list[int] = []
        self.discovered = False

    def solve(self, c, lbx, ubx, lo, hi, x0, *, seeds=None, purpose="", retry=True, batch=True):
        v = np.asarray(lbx, float)[:, 0]
        w = np.c_[v, v * v]
        ok = np.ones(len(v), bool)
        if batch:
            ok &= v != 0
            if self.discovered:
                self.after_discovery.append(len(v))
        else:
            self.discovered = True
            if self.better_at is not None:
                w[v == self.better_at, 1] -= self.gain
        w[~ok] = np.nan
        return w, ok


def _band(nlp: _Recorder, n: int = 101) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.linspace(0.0, 1.0, n)
    lbx = ubx = np.c_[v, np.zeros(n)]
    lo = hi = np.zeros((n, 1))
    disc = _discovery_rows(n)
    grid = np.linspace(0.0, 1.0, 5)[:, None]
    cand = _Candidates(np.stack([np.c_[np.full(5, s), grid[:, 0]] for s in v[disc]]), grid,
                       np.zeros((len(disc), 5)))
    w, ok = _extremise(nlp, np.array([0.0, 1.0]), v, lbx, ubx, lo, hi, np.c_[v, v], np.zeros((0, 2)),
                       "band min u", disc, cand)
    return v, w, ok


def test_a_filled_hole_goes_to_its_neighbours_only():
    nlp = _Recorder()
    v, w, ok = _band(nlp)
    assert ok.all() and np.allclose(w[:, 1], v * v)          # v = 0 solved by the discovery
    assert sum(nlp.after_discovery) <= 2                      # its one neighbour tried from it


def test_a_better_branch_is_carried_across_the_band():
    at = float(np.linspace(0.0, 1.0, 101)[_discovery_rows(101)[4]])
    nlp = _Recorder(better_at=at, alone_gain=0.1)
    v, w, ok = _band(nlp)
    assert ok.all()
    assert np.isclose(w[v == at, 1][0], at * at - 0.1)
    assert sum(nlp.after_discovery) >= 2 * len(v)             # both sweeps over every sample
