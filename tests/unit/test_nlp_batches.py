"""The boundary NLP's batches: a chunk that fails is split until the bad point is alone, the other
points keep batch solutions equal to solving them one by one, short chunks are padded only to the
next power of two, and every failure is logged once."""

import math

import numpy as np
import pytest
from gaitsynth.models import IP2D
from gaitsynth.regions.nlp import BoundaryNLP
from gaitsynth.regions.one_step import make_domain

from gaitsynth.errors import GaitsynthError


def _band_problem(nlp, v, target):
    lbx, ubx = make_domain(nlp.model, 11).decision_bounds(v)
    c = np.zeros(nlp.dim)
    c[1] = 1.0                                   # the smallest step size x at each v0
    lo = np.asarray(target, float).reshape(-1, 1)
    x0 = np.c_[v, np.full(len(v), 0.6), np.full(len(v), 0.1)]
    return c, lbx, ubx, lo, lo.copy(), x0


def test_a_failing_chunk_is_split_down_to_its_bad_point():
    nlp = BoundaryNLP(IP2D())
    v = np.linspace(0.2, 0.6, 9)
    target = np.full(9, 0.3)
    target[4] = 1.0                              # v1 = 1 from v0 = 0.4: no step reaches it
    c, lbx, ubx, lo, hi, x0 = _band_problem(nlp, v, target)
    w, ok = nlp.solve(c, lbx, ubx, lo, hi, x0)
    assert ok.tolist() == [True] * 4 + [False] + [True] * 4
    assert np.isnan(w[4]).all()
    assert nlp.log.failures + nlp.log.infeasible == 1 and len(nlp.log.failed_points) == 1
    # the others are the optima of their own problems, solved alone
    for k in np.flatnonzero(ok):
        wk, okk = BoundaryNLP(IP2D()).solve(c, lbx[k:k + 1], ubx[k:k + 1], lo[k:k + 1], hi[k:k + 1], x0[k:k + 1])
        assert okk[0] and abs(wk[0, 1] - w[k, 1]) < 1e-8


def test_short_chunks_are_padded_to_the_next_power_of_two():
    nlp = BoundaryNLP(IP2D())
    v = np.linspace(0.25, 0.5, 5)
    c, lbx, ubx, lo, hi, x0 = _band_problem(nlp, v, np.full(5, 0.3))
    _, ok = nlp.solve(c, lbx, ubx, lo, hi, x0)
    assert ok.all() and nlp.log.nlp_solves == 8   # one NLP of 8 points (5 and 3 repeats), not 64


def test_rows_that_bound_one_variable_leave_the_nlp_only_where_the_bounds_imply_them():
    # 12 rows: the v0, x, p ranges and the two limits bound one variable each; 5 rows remain
    nlp = BoundaryNLP(IP2D(x_max=0.9, p_max=0.4))
    p = nlp._problem
    assert (p.n_rows, p.n_lean_rows) == (12, 5)
    assert sorted(zip(p.bound_var.tolist(), p.bound_val.tolist(), p.bound_upper.tolist())) == [
        (0, 0.0, False), (0, 1.0, True), (1, 0.0, False), (1, 0.9, True), (1, 2.0, True),
        (2, 0.0, False), (2, 0.4, True)]
    v = np.linspace(0.3, 0.5, 3)
    lbx, ubx = make_domain(nlp.model, 11).decision_bounds(v)
    assert nlp._implied(lbx, ubx)
    wide = ubx.copy()
    wide[:, 1] = 1.5                                  # the step-size limit is not implied by these bounds
    assert not nlp._implied(lbx, wide)
    c = np.zeros(nlp.dim)
    c[1] = -1.0                                       # the largest step size
    lo = np.full((3, 1), 0.3)
    x0 = np.c_[v, np.full(3, 0.6), np.full(3, 0.1)]
    w_lean, ok_lean = nlp.solve(c, lbx, ubx, lo, lo, x0)
    w_full, ok_full = nlp.solve(c, lbx, wide, lo, lo, x0)   # the row x <= 0.9 stays in this NLP
    assert ok_lean.all() and ok_full.all()
    assert np.all(w_full[:, 1] <= 0.9 + 1e-9)
    np.testing.assert_allclose(w_lean, w_full, atol=1e-8)


class _RowLimitedIP(IP2D):
    """The limited IP with its step-time limit kept as an NLP row at fixed states too."""

    @property
    def fixed_state_rows(self):
        return ()


def test_the_step_time_limit_is_a_step_size_bound_at_fixed_states():
    model = IP2D(t_min=0.5, p_max=0.4)
    v = np.array([0.0, 1e-3, 0.2, 0.5, 0.9])
    lo, hi = model.fixed_state_bounds(v[:, None])
    row = model.row_names.index("t_min")
    g = lambda x: model.constraint_values(v[:, None], np.c_[x, np.zeros(len(v))])[:, row]
    assert np.all(g(lo[:, 0]) <= 0) and np.all(g(lo[:, 0] * (1 - 1e-9))[1:] > 0)   # the bound is the row's root
    assert lo[0, 0] < 1e-15                           # at rest any step lasts forever
    np.testing.assert_array_equal(hi, np.tile([2.0, 0.4], (len(v), 1)))
    assert IP2D().fixed_state_rows == () and IP2D().fixed_state_bounds(v[:, None])[0].shape == (5, 2)
    for bad in ([[math.nan]], [[math.inf]], [[0.3, 0.1]]):
        with pytest.raises(GaitsynthError, match="^state must be finite"):
            model.fixed_state_bounds(bad)


def test_fixed_state_solves_impose_the_limit_as_a_bound_with_the_same_band_ends():
    v = np.linspace(0.35, 0.6, 6)
    ends = []
    for model in (IP2D(t_min=0.5), _RowLimitedIP(t_min=0.5)):
        nlp = BoundaryNLP(model)
        c, lbx, ubx, lo, hi, x0 = _band_problem(nlp, v, np.full(len(v), 0.5))
        w, ok = nlp.solve(c, lbx, ubx, lo, hi, x0)
        assert ok.all()
        ends.append(w[:, 1])
        assert any(key[3] for key in nlp._problem.solvers) == (model.fixed_state_rows != ())
    np.testing.assert_allclose(ends[0], ends[1], atol=1e-9)
    # the limit is active on these band ends: the smallest step whose stance lasts t_min
    assert np.sum(np.isclose(ends[0], IP2D(t_min=0.5).fixed_state_bounds(v[:, None])[0][:, 0], atol=1e-12)) >= 3
