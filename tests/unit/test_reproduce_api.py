"""gs.reproduce: the reproduction from a script, with the CLI's checks as GaitsynthErrors."""

import json

import pytest

import gaitsynth as gs


def test_a_script_reproduces_a_study_and_reads_its_claims(tmp_path):
    counts = gs.reproduce(tmp_path, quick=True, only=["models"], executor="serial", quiet=True)
    claims = json.loads((tmp_path / "claims.json").read_text())
    assert (tmp_path / "report.md").is_file() and claims
    assert sum(counts[k] for k in ("reproduced", "differs", "new")) == len(claims)
    again = gs.reproduce(tmp_path, quick=True, only=["models"], executor="serial", quiet=True)
    assert again == counts                                 # from the cache, the same report


@pytest.mark.parametrize("kwargs, message", [
    ({"executor": "threads"}, "executor must be one of auto, serial, process, dask"),
    ({"quick": "yes"}, "quick must be True or False"),
    ({"use_cache": 1}, "use_cache must be True or False"),
    ({"only": "models"}, "only must be a list of study names"),
    ({"only": ["model"]}, "--only must name studies among"),
    ({"workers": 0}, "--workers must be an integer >= 1"),
    ({"workers": float("nan")}, "--workers must be an integer >= 1"),
    ({"workers": 2.5}, "--workers must be an integer >= 1"),
    ({"only": ["models", 3]}, "--only must name studies among .*; got 3"),
])
def test_bad_arguments_name_the_parameter_before_any_work(tmp_path, kwargs, message):
    with pytest.raises(gs.GaitsynthError, match=message):
        gs.reproduce(tmp_path / "out", quiet=True, **kwargs)
    assert not (tmp_path / "out").exists()
