"""Set types: interval algebra, extended-region unions, grid sets (with property tests)."""

import numpy as np
from gaitsynth.regions.sets import MERGE_GAP, ExtendedRegion, GridSet, IntervalSet
from hypothesis import given, settings
from hypothesis import strategies as st


def intervals():
    pair = st.tuples(st.floats(0, 1), st.floats(0, 1)).map(lambda t: (min(t), max(t)))
    return st.lists(pair, max_size=5).map(lambda pairs: IntervalSet(np.array(pairs).reshape(-1, 2)))


@settings(max_examples=200, deadline=None)
@given(a=intervals(), b=intervals())
def test_interval_algebra_measures(a, b):
    # gaps narrower than MERGE_GAP close (solver noise), so each identity holds to that per gap
    slack = 1e-12 + 20 * MERGE_GAP
    u, i = a.union(b), a.intersection(b)
    assert abs(u.measure + i.measure - a.measure - b.measure) < slack
    d = a.difference(b)
    assert abs(d.measure - (a.measure - i.measure)) < slack
    assert i.measure <= min(a.measure, b.measure) + slack
    pts = np.linspace(0, 1, 101)
    np.testing.assert_array_equal(u.contains(pts), a.contains(pts) | b.contains(pts))


def test_interval_basics():
    s = IntervalSet([[0.5, 0.7], [0.0, 0.2], [0.15, 0.3]])
    assert s.to_list() == [[0.0, 0.3], [0.5, 0.7]]
    assert abs(s.measure - 0.5) < 1e-15 and s.bounds == (0.0, 0.7)
    assert s.contains([0.1, 0.4, 0.7]).tolist() == [True, False, True]
    assert IntervalSet.point(0.3).measure == 0 and IntervalSet.point(0.3).contains(0.3)
    assert np.allclose(s.distance_to_boundary([0.1, 0.6]), [0.1, 0.1])
    assert IntervalSet.from_mask(np.arange(6), [0, 1, 1, 0, 1, 0]).to_list() == [[1, 2], [4, 4]]
    assert IntervalSet([[0, 1]]).difference(IntervalSet([[0.2, 0.3]])).to_list() == [[0, 0.2], [0.3, 1]]
    assert abs(IntervalSet([[0, 1]]).hausdorff(IntervalSet([[0, 0.9]])) - 0.1) < 1e-12


def test_extended_union_keeps_separate_bands_and_witnesses():
    v0 = np.array([0.0, 0.5, 1.0])
    a = ExtendedRegion("x", v0, np.array([[0.0, 0.2], [0.1, 0.3], [np.nan, np.nan]])[:, None, :],
                       np.arange(3 * 2 * 3, dtype=float).reshape(3, 1, 2, 3))
    b = ExtendedRegion("x", v0, np.array([[0.5, 0.6], [0.25, 0.4], [0.2, 0.3]])[:, None, :],
                       100 + np.arange(3 * 2 * 3, dtype=float).reshape(3, 1, 2, 3))
    u = a.union(b)
    assert u.n_bands.tolist() == [2, 1, 1]
    assert u.bands[1, 0].tolist() == [0.1, 0.4]
    assert u.witnesses[1, 0, 0, 0] == a.witnesses[1, 0, 0, 0]     # low end from a
    assert u.witnesses[1, 0, 1, 0] == b.witnesses[1, 0, 1, 0]     # high end from b
    assert a.is_subset_of(u) and b.is_subset_of(u) and not u.is_subset_of(a)
    assert u.projection().to_list() == [[0.0, 1.0]]
    assert u.contains([0.0, 0.0, 0.0], [0.1, 0.3, 0.55]).tolist() == [True, False, True]
    assert abs(u.measure - np.trapezoid([0.3, 0.3, 0.1], v0)) < 1e-12


def test_grid_set_index_and_projection():
    g = GridSet((np.linspace(0, 1, 11), np.linspace(0, 2, 5)), np.zeros((11, 5), bool))
    idx, inside = g.index(np.array([[0.31, 1.6], [1.06, 0.0], [-0.04, 0.0]]))
    assert idx[0].tolist() == [3, 3] and inside.tolist() == [True, False, True]
    m = g.mask.copy()
    m[3, 1] = True
    g2 = GridSet(g.axes, m)
    assert g2.projection(0).sum() == 1 and g2.contains(np.array([[0.3, 0.5]]))[0]
    assert abs(g2.measure - 0.1 * 0.5) < 1e-15


def test_issubset_needs_each_interval_inside_one_interval():
    from gaitsynth.regions.sets import IntervalSet
    a = IntervalSet([[0.1, 0.2], [0.5, 0.6]])
    assert a.issubset(IntervalSet([[0.0, 1.0]])) and IntervalSet.empty().issubset(a)
    assert not a.issubset(IntervalSet([[0.0, 0.3], [0.4, 0.55]]))
    assert a.issubset(IntervalSet([[0.0, 0.3], [0.4, 0.55]]), tol=0.05)
    # both ends inside the set is not enough: [0.1, 0.6] spans the gap (0.2, 0.5) of a
    assert not IntervalSet([[0.1, 0.6]]).issubset(a) and bool(a.contains([0.1, 0.6]).all())


def _union_one_sample_at_a_time(a, b, gap):
    """The per-sample union written plainly (sort the bands by lower end; each band overlapping
    the last merged one within ``gap`` extends it, any other starts a new one): the reference of
    the vectorised ExtendedRegion.union."""
    cat = np.concatenate([a.bands, b.bands], axis=1)
    wcat = np.concatenate([a.witnesses, b.witnesses], axis=1)
    merged = []
    for i in range(cat.shape[0]):
        rows = sorted(((k, lo, hi) for k, (lo, hi) in enumerate(cat[i]) if not np.isnan(lo)), key=lambda r: r[1])
        out = []
        for k, lo, hi in rows:
            if out and lo <= out[-1][2] + gap:
                if hi > out[-1][2]:
                    out[-1][2], out[-1][3] = hi, k
            else:
                out.append([k, lo, hi, k])
        merged.append(out)
    K = max(1, max(len(m) for m in merged))
    bands = np.full((cat.shape[0], K, 2), np.nan)
    wit = np.full((cat.shape[0], K, 2, wcat.shape[-1]), np.nan)
    for i, out in enumerate(merged):
        for k, (klo, lo, hi, khi) in enumerate(out):
            bands[i, k] = lo, hi
            wit[i, k, 0], wit[i, k, 1] = wcat[i, klo, 0], wcat[i, khi, 1]
    return bands, wit


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), ka=st.integers(1, 3), kb=st.integers(1, 3),
       gap=st.sampled_from([0.0, 0.05]))
def test_extended_union_is_the_per_sample_union(seed, n, ka, kb, gap):
    rng = np.random.default_rng(seed)

    def region(k):
        lo = rng.choice([np.nan, 0.0, 0.1, 0.2, 0.3, 0.5], size=(n, k))   # touching, nested, equal ends
        bands = np.stack([lo, lo + rng.choice([0.0, 0.05, 0.1, 0.3], size=(n, k))], axis=-1)
        return ExtendedRegion("x", np.arange(n, dtype=float), bands, rng.normal(size=(n, k, 2, 3)))
    a, b = region(ka), region(kb)
    bands, wit = _union_one_sample_at_a_time(a, b, gap)
    u = a.union(b, gap=gap)
    np.testing.assert_array_equal(u.bands, bands)
    np.testing.assert_array_equal(u.witnesses, wit)
    np.testing.assert_array_equal(ExtendedRegion("x", a.v0, a.bands).union(ExtendedRegion("x", b.v0, b.bands),
                                                                            gap=gap).bands, bands)
