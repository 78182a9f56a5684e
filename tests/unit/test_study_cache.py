"""The study cache of ``gaitsynth reproduce`` (studies/cache.py): a JSON file that gives back the
study as it was (non-finite floats, array dtypes and shapes), finds it whatever the spelling of the
output folder, and is ignored, never trusted and never a traceback, when it does not match."""

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
from gaitsynth.studies import cache as study_cache
from gaitsynth.studies.cache import cache_path, load_cached, save_cached
from gaitsynth.studies.claims import StudyOutput, check, claim

from gaitsynth.results import same

HEADER = {"mode": "quick", "code_version": "0123456789abcdef", "version": "x", "commit": None}


def _study(out):
    """A study with what the real ones hold: a figure in out/figures, claims with non-finite
    values, a check, arrays of several dtypes and shapes, nested meta."""
    fig = out / "figures" / "fig-a.png"
    fig.parent.mkdir(parents=True, exist_ok=True)
    fig.write_bytes(b"\x89PNG")
    claims = [claim("c-eq", "1.1", "a printed value", "0.82", 0.8204),
              claim("c-nan", "1.2", "not computed", "0.5", float("nan")),
              claim("c-new", "1.3", "a new result", None, 3.0, explain="{x:.1f}", values={"x": float("inf")}),
              claim("c-count", "1.4", "a count", 3, 3)]
    arrays = {"grid": np.array([[1.0, np.nan], [-np.inf, 2.5]]), "mask": np.array([True, False]),
              "steps": np.array(7), "ids": np.arange(3, dtype=np.int32)}
    return StudyOutput("s", "Ch. 1", "a summary", [("a", str(fig), "a caption")], claims, arrays,
                       {"front": [{"nu": 0.5, "tcot": 0.1}], "n": 3}, [check("k", "a check", 1e-12, 1e-9)])


def _arrays_equal(a, b):
    return a.keys() == b.keys() and all(a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k], equal_nan=True)
                                        for k in a)


def test_a_study_comes_back_as_it_was(tmp_path):
    study = _study(tmp_path)
    path = save_cached(tmp_path, "s", HEADER, study, 1.5)
    assert path == cache_path(tmp_path, "s", HEADER) and path.suffix == ".json"
    json.loads(path.read_text())     # strict JSON (no NaN literals)
    loaded, seconds = load_cached(tmp_path, "s", HEADER)
    assert seconds == 1.5
    assert same(loaded.claims, study.claims) and same(loaded.checks, study.checks)
    assert (loaded.name, loaded.chapter, loaded.summary, loaded.figures) == (study.name, study.chapter, study.summary,
                                                                              study.figures)
    assert _arrays_equal(loaded.arrays, study.arrays) and loaded.meta == study.meta


def test_the_cache_is_keyed_by_study_mode_and_code_version(tmp_path):
    save_cached(tmp_path, "s", HEADER, _study(tmp_path), 1.0)
    assert load_cached(tmp_path, "s", {**HEADER, "commit": "abc"}) is not None   # the commit is not in the key
    for other in ({**HEADER, "mode": "full"}, {**HEADER, "code_version": "fedcba9876543210"}):
        assert load_cached(tmp_path, "s", other) is None
    assert load_cached(tmp_path, "t", HEADER) is None


@pytest.mark.parametrize("spelling", ["relative", "dotted", "from-below"])
def test_any_spelling_of_the_folder_finds_the_cache(tmp_path, monkeypatch, spelling):
    out = tmp_path / "out"
    save_cached(out, "s", HEADER, _study(out), 1.0)          # written with the absolute path
    (tmp_path / "below").mkdir()
    monkeypatch.chdir(tmp_path / "below" if spelling == "from-below" else tmp_path)
    spelled = {"relative": "out", "dotted": "./out/", "from-below": "../out"}[spelling]
    loaded, _ = load_cached(Path(spelled), "s", HEADER)
    (fig_id, path, _), = loaded.figures
    assert Path(path) == Path(spelled) / "figures" / "fig-a.png"    # this run's spelling: the report links work
    assert Path(path).relative_to(Path(spelled)).as_posix() == "figures/fig-a.png"


def test_a_moved_folder_keeps_its_cache(tmp_path):
    save_cached(tmp_path / "a", "s", HEADER, _study(tmp_path / "a"), 1.0)
    (tmp_path / "a").rename(tmp_path / "b")
    loaded, _ = load_cached(tmp_path / "b", "s", HEADER)
    assert loaded.figures[0][1] == str(tmp_path / "b" / "figures" / "fig-a.png")


def _edit(doc_change, sign=True):
    """An edit of the cache file; ``sign``: its digest made again (so the checks behind the digest
    are what refuses it), else left as it was (a hand edit)."""
    def change(path):
        doc = json.loads(path.read_text())
        doc_change(doc)
        if sign:
            doc["sha256"] = study_cache._digest({k: v for k, v in doc.items() if k != "sha256"})
        path.write_text(json.dumps(doc))
    return change


def _outside(doc):
    doc["output"]["figures"][0][1] = "../elsewhere.png"


MISMATCHES = {
    "wrong-shape JSON": lambda path: path.write_text('["not a study", 1.0]'),
    "a JSON number": lambda path: path.write_text("3"),
    "a pickle": lambda path: path.write_bytes(pickle.dumps(("not a study", 1.0))),
    "not UTF-8": lambda path: path.write_bytes(b"\xff\xfe{"),
    "truncated": lambda path: path.write_text(path.read_text()[: len(path.read_text()) // 2]),
    "deeply nested": lambda path: path.write_text("[" * 100_000 + "]" * 100_000),
    "another format": _edit(lambda d: d.update(format="gaitsynth-study-cache/0")),
    "another key": _edit(lambda d: d.update(code_version="0" * 16)),
    "an extra field": _edit(lambda d: d.update(extra=1)),
    "a missing field": _edit(lambda d: d["output"].pop("checks")),
    "an extra claim field": _edit(lambda d: d["output"]["claims"][0].update(extra=1)),
    "a claim field missing": _edit(lambda d: d["output"]["claims"][0].pop("status")),
    "a string for a float": _edit(lambda d: d["output"]["claims"][0].update(ours="0.82")),
    "a bool for a float": _edit(lambda d: d["output"]["claims"][0].update(ours=True)),
    "an unknown status": _edit(lambda d: d["output"]["claims"][0].update(status="fine")),
    "a claim as a list": _edit(lambda d: d["output"].update(claims=[[1, 2]])),
    "a figure of two fields": _edit(lambda d: d["output"].update(figures=[["a", "figures/fig-a.png"]])),
    "a figure outside": _edit(_outside),
    "a negative run time": _edit(lambda d: d.update(seconds=-1.0)),
    "a run time as text": _edit(lambda d: d.update(seconds="1")),
    "an array not base64": _edit(lambda d: d["output"]["arrays"].update(grid="not base64!")),
    "an array of other bytes": _edit(lambda d: d["output"]["arrays"].update(grid="AAAA")),
    "no arrays": _edit(lambda d: d["output"].pop("arrays")),
    "a hand-edited ours": _edit(lambda d: d["output"]["claims"][0].update(ours=0.5), sign=False),
    "a hand-edited status": _edit(lambda d: d["output"]["claims"][1].update(status="reproduced"), sign=False),
    "no digest": _edit(lambda d: d.pop("sha256"), sign=False),
    "format 1 (no digest)": _edit(lambda d: (d.pop("sha256"), d.update(format="gaitsynth-study-cache/1")), sign=False),
}


@pytest.mark.parametrize("what", sorted(MISMATCHES))
def test_a_cache_that_does_not_match_is_ignored(tmp_path, what):
    out = tmp_path / "out"
    path = save_cached(out, "s", HEADER, _study(out), 1.0)
    (tmp_path / "elsewhere.png").write_bytes(b"\x89PNG")   # where "a figure outside" points: it exists
    assert load_cached(out, "s", HEADER) is not None
    MISMATCHES[what](path)
    assert load_cached(out, "s", HEADER) is None


def test_an_absolute_figure_path_is_refused(tmp_path):
    path = save_cached(tmp_path, "s", HEADER, _study(tmp_path), 1.0)
    _edit(lambda d: d["output"]["figures"][0].__setitem__(1, str(tmp_path / "figures" / "fig-a.png")))(path)
    assert load_cached(tmp_path, "s", HEADER) is None


def test_a_missing_figure_means_recompute(tmp_path):
    save_cached(tmp_path, "s", HEADER, _study(tmp_path), 1.0)
    (tmp_path / "figures" / "fig-a.png").unlink()
    assert load_cached(tmp_path, "s", HEADER) is None
