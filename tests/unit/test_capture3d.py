"""The 3D point-foot LIP's N-step capture regions on the ground (#13 part 4): exact areas against
an independent integrand (quad) and against counted cells with a simulated capture recursion,
nestedness, the radial reduction by brute force over 2D steps, validation, round trips, and the
regions study's claims."""

import math
import warnings

import numpy as np
import pytest
from gaitsynth.models import capture_radius
from gaitsynth.regions.plane.capture import CaptureRegions3D, capture_areas_grid, capture_regions_3d
from scipy.integrate import IntegrationWarning, quad

import gaitsynth as gs

# (r0, step_max, t_min): Koolen's state with the study's limits; the ICP's ray entering the disk;
# r0 = 0; r0 just below d_1 (A_1 a segment); a long stance time; r0 just below d_∞
CASES = [(0.76, 0.8, 0.3), (0.4, 0.8, 0.3), (0.0, 0.8, 0.3), (0.59, 0.8, 0.3), (0.3, 1.2, 0.9),
         (2.2, 0.8, 0.3), (0.159, 0.943, 0.356)]


def chord(x, r0, step_max, t_min, d):
    """|{y : (x, y) ∈ A}| from the definition: |f| <= step_max and the distance from f to the
    ICP's path {r0 e^t : t >= t_min} (a ray on +x, or the point 0) at most d."""
    disk = math.sqrt(max(step_max ** 2 - x * x, 0.0)) if abs(x) <= step_max else -1.0
    start = r0 * math.exp(t_min)
    if r0 == 0:
        tube = math.sqrt(d * d - x * x) if abs(x) <= d else -1.0
    else:
        tube = d if x >= start else (math.sqrt(d * d - (x - start) ** 2) if start - x <= d else -1.0)
    w = min(disk, tube)
    return 2 * w if w > 0 else 0.0


def quad_area(r0, step_max, t_min, d):
    start = r0 * math.exp(t_min)
    kinks = [start, start - d, math.sqrt(max(step_max ** 2 - d * d, 0.0))]     # where the chord's formula changes
    if start > 0:
        kinks.append((step_max ** 2 - d * d + start ** 2) / (2 * start))       # the two circles cross
    pts = [p for p in kinks if -step_max < p < step_max]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        return quad(chord, -step_max, step_max, args=(r0, step_max, t_min, d), points=pts or None,
                    epsabs=1e-12, epsrel=1e-12, limit=400)[0]


def test_koolen_state_at_the_study_limits():
    c = gs.capture.capture_regions_3d(0.76, step_max=0.8, t_min=0.3)
    assert isinstance(c, gs.capture.CaptureRegions3D) and c.check() == []
    assert c.capturable and c.steps_needed == 2                # d_1 = 0.593 < 0.76 <= d_2 = 1.032
    assert c.areas[0] == 0 and c.a1_length == 0                 # the ICP leaves the disk before t_min
    assert c.area_inf == pytest.approx(math.pi * 0.64, rel=1e-14)  # A_∞ is every reachable foothold
    assert c.two_step_ratio == pytest.approx(c.area(2) / c.area_inf, rel=1e-15)
    # against the definition (the footholds' chords integrated by quad), not a pinned value of ours
    assert c.two_step_ratio == pytest.approx(quad_area(0.76, 0.8, 0.3, float(c.radii[1])) / (math.pi * 0.64), abs=1e-9)
    np.testing.assert_allclose(c.radii, [capture_radius(n, 0.8, 0.3) for n in range(c.n_max + 1)], rtol=1e-14)
    assert c.d_inf == pytest.approx(capture_radius(math.inf, 0.8, 0.3), rel=1e-14)


@pytest.mark.parametrize("r0,step_max,t_min", CASES)
def test_exact_areas_against_quad_of_the_definition(r0, step_max, t_min):
    c = capture_regions_3d(r0, step_max=step_max, t_min=t_min, n_max=6)
    assert c.check() == []
    for n in [*range(1, 7), math.inf]:
        d = c.d_inf if n == math.inf else float(c.radii[n - 1])
        assert c.area(n) == pytest.approx(quad_area(r0, step_max, t_min, d), abs=1e-10), n
        xs = np.linspace(-step_max, step_max, 97)
        w = c.half_width(n, xs)
        np.testing.assert_allclose(2 * np.maximum(w, 0), [chord(x, r0, step_max, t_min, d) for x in xs], atol=1e-12)


@pytest.mark.parametrize("r0,step_max,t_min", CASES)
def test_exact_areas_against_counted_cells(r0, step_max, t_min):
    c = capture_regions_3d(r0, step_max=step_max, t_min=t_min, n_max=6)
    g = capture_areas_grid(r0, step_max=step_max, t_min=t_min, n_max=6, cell=step_max / 400)
    assert g.undecided == 0
    exact, counted = np.r_[c.areas, c.area_inf], np.r_[g.areas, g.area_inf]
    # relative 1e-3 (absolute 1e-3 of the disk for regions under 5 % of it); the count errs by ~1e-4
    np.testing.assert_allclose(counted, exact, rtol=1e-3, atol=1e-3 * 0.05 * c.disk_area)


def test_regions_are_nested():
    rng = np.random.default_rng(7)
    for _ in range(25):
        sm, tm = rng.uniform(0.2, 1.5), rng.uniform(0.05, 1.0)
        r0 = rng.uniform(0, sm / math.expm1(tm))
        c = capture_regions_3d(r0, step_max=sm, t_min=tm, n_max=8)
        assert c.check() == []
        a = np.r_[c.areas, c.area_inf]
        assert np.all(np.diff(a) >= -1e-14) and a[-1] <= c.disk_area * (1 + 1e-14)
        xs = np.linspace(-sm, sm, 201)
        widths = [c.half_width(n, xs) for n in [*range(1, 9), math.inf]]
        for inner, outer in zip(widths, widths[1:]):   # A_N ⊂ A_{N+1} ⊂ ... ⊂ A_∞ chord by chord
            assert np.all(inner <= outer + 1e-14)
        assert c.steps_needed == next(n for n in range(1000) if capture_radius(n, sm, tm) >= r0 - 1e-15)


def _best_first_step(r, step_max, t_min):
    """Brute force over 2D steps: the smallest |r e^t − f| over t in a grid from t_min and f on a
    polar grid of the disk |f| <= step_max (any direction, not only along r)."""
    ts = t_min + np.array([0.0, 0.02, 0.1, 0.3, 0.8])
    rad = np.linspace(0.0, step_max, 41)
    ang = np.linspace(0.0, 2 * np.pi, 1440, endpoint=False)
    f = (rad[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)[None]).reshape(-1, 2)
    p = np.exp(ts)[:, None] * r[None, :]
    return float(np.sqrt(((p[:, None, :] - f[None, :, :]) ** 2).sum(-1)).min())


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_radial_reduction_by_brute_force_over_2d_steps(n):
    """The induction step of C_N = {|r| <= d_N} for the 2D state: from |r| slightly below d_N
    some 2D step (at some time) lands in the disk of d_{N−1}, from slightly above none does, and
    no step beats the radial one at t_min (C_1: r e^{t_min} in the disk, needs no search)."""
    sm, tm = 0.8, 0.3
    d, d_prev = capture_radius(n, sm, tm), capture_radius(n - 1, sm, tm)
    rng = np.random.default_rng(n)
    for phi in rng.uniform(0, 2 * np.pi, 4):
        u = np.array([math.cos(phi), math.sin(phi)])
        for scale, capturable in ((0.98, True), (1.02, False)):
            r = scale * d * u
            best = _best_first_step(r, sm, tm)
            radial = max(0.0, scale * d * math.exp(tm) - sm)
            assert best >= radial - 1e-12                  # the grid is a subset of the steps
            assert best <= radial + 1e-4                   # and holds the radial step to its resolution
            assert (best <= d_prev) is capturable


def test_no_2d_strategy_beats_the_radial_one():
    """Three steps with random times and footholds never bring |r| lower than the greedy radial
    recursion r -> max(0, r e^{t_min} − step_max)."""
    sm, tm = 0.8, 0.3
    rng = np.random.default_rng(3)
    r = rng.normal(size=(20000, 2)) * 1.2
    rho = np.linalg.norm(r, axis=1)
    for _ in range(3):
        t = tm + rng.exponential(0.2, len(r))
        f = rng.normal(size=r.shape)
        f *= (sm * np.sqrt(rng.uniform(size=len(r))) / np.linalg.norm(f, axis=1))[:, None]
        r = r * np.exp(t)[:, None] - f
        rho = np.maximum(0.0, rho * math.exp(tm) - sm)
        assert np.all(np.linalg.norm(r, axis=1) >= rho - 1e-12)


def test_initial_state_not_capturable():
    d_inf = capture_regions_3d(0.0, step_max=0.8, t_min=0.3).d_inf      # r0 = d_∞: stays on the boundary
    for r0 in (d_inf, 1.5 * d_inf, 1e6):
        c = capture_regions_3d(r0, step_max=0.8, t_min=0.3, n_max=4)
        assert not c.capturable and c.steps_needed == -1 and "not capturable" in c.note
        assert np.all(c.areas == 0) and c.area_inf == 0 and math.isnan(c.two_step_ratio)
        assert np.all(np.isnan(c.ratios)) and c.check() == []
        assert np.all(c.half_width(math.inf, np.linspace(-0.8, 0.8, 11)) <= 0)
    c = capture_regions_3d(0.999 * d_inf, step_max=0.8, t_min=0.3, n_max=4)
    assert c.capturable and c.area_inf > 0 and c.two_step_ratio == 0 and c.steps_needed > 4


def test_standing_on_the_capture_point_and_one_step_segment():
    c = capture_regions_3d(0.0, step_max=0.8, t_min=0.3, n_max=3)
    assert c.capturable and c.steps_needed == 0 and c.note == ""
    np.testing.assert_allclose(c.areas, [math.pi * min(0.8, d) ** 2 for d in c.radii[:3]], rtol=1e-14)
    d1 = capture_radius(1, 0.8, 0.3)
    seg = capture_regions_3d(0.99 * d1, step_max=0.8, t_min=0.3)
    assert seg.steps_needed == 1 and seg.areas[0] == 0 and seg.a1_length == pytest.approx(0.8 - 0.99 * d1 * math.exp(0.3))
    assert capture_regions_3d(1.01 * d1, step_max=0.8, t_min=0.3).a1_length == 0


@pytest.mark.parametrize("kwargs,needle", [
    ({"step_max": -0.1}, "step_max"), ({"step_max": 0.0}, "step_max"), ({"step_max": float("nan")}, "step_max"),
    ({"step_max": float("inf")}, "step_max"), ({"t_min": 0.0}, "t_min"), ({"t_min": -1.0}, "t_min"),
    ({"t_min": float("nan")}, "t_min"), ({"t_min": float("inf")}, "t_min"), ({"r0": -0.01}, "r0"),
    ({"r0": float("nan")}, "r0"), ({"r0": float("inf")}, "r0"), ({"r0": "fast"}, "r0"), ({"n_max": 0}, "n_max"),
    ({"n_max": 2.5}, "n_max"), ({"n_max": True}, "n_max"), ({"n_max": 1001}, "n_max"),
])
def test_bad_arguments_name_the_parameter(kwargs, needle):
    for fn in (gs.capture.capture_regions_3d, capture_areas_grid):
        with pytest.raises(gs.GaitsynthError, match=needle) as err:
            fn(**kwargs)
        assert isinstance(err.value, ValueError)
    with pytest.raises(gs.GaitsynthError, match="cell"):
        capture_areas_grid(cell=1.0)
    with pytest.raises(gs.GaitsynthError, match="n must be"):
        gs.capture.capture_regions_3d(n_max=3).area(4)


def test_extreme_limits_do_not_crash():
    tiny = capture_regions_3d(0.76, step_max=0.8, t_min=1e-12, n_max=2)      # d_∞ ~ 8e11: A_∞ the whole disk
    assert tiny.capturable and tiny.area_inf == pytest.approx(tiny.disk_area) and tiny.check() == []
    huge = capture_regions_3d(0.76, step_max=0.8, t_min=1e6, n_max=2)         # no step ever helps
    assert not huge.capturable and math.isnan(huge.two_step_ratio) and huge.check() == []
    still = capture_regions_3d(0.0, step_max=1e6, t_min=1e6, n_max=1)
    assert still.capturable and still.steps_needed == 0 and math.isnan(still.two_step_ratio) and still.note


def test_round_trip_and_plot(tmp_path):
    for r0 in (0.76, 5.0):
        c = gs.capture.capture_regions_3d(r0, step_max=0.8, t_min=0.3, n_max=4)
        path = c.save(tmp_path / f"cap{r0}")
        for back in (CaptureRegions3D.load(path), gs.load(tmp_path / f"cap{r0}"), CaptureRegions3D.from_dict(c.to_dict())):
            assert type(back) is CaptureRegions3D and gs.same(back, c)
        assert isinstance(back.n_max, int) and isinstance(back.capturable, bool)
        ax = c.plot()
        assert ax.get_xlabel().startswith("foothold")
        ax.figure.clf()
    g = capture_areas_grid(cell=0.008)
    assert gs.same(gs.load(g.save(tmp_path / "grid")), g)



def test_regions_study_claims():
    from gaitsynth.studies.thesis_regions import _capture_3d
    saved = []
    claims, checks, meta = _capture_3d(lambda fig, name, caption: saved.append((name, caption)))
    by = {c.id: c for c in claims}
    ratio = by["capture-3d-two-step-ratio"]
    assert ratio.thesis == 0.5 and ratio.ours == pytest.approx(capture_regions_3d(0.76, step_max=0.8, t_min=0.3).two_step_ratio)
    assert ratio.status == "differs" and "step_max 0.8" in ratio.description and "t_min 0.3" in ratio.description
    assert by["capture-3d-two-step-capturable"].status == "reproduced"
    assert all(c.passed for c in checks), checks
    assert saved[0][0] == "capture-3d-regions" and len(meta["table"]) == 16
