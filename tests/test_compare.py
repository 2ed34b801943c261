"""`piper-jax compare`: two runs' metrics matched row by row, the first difference named."""

import gzip
import json
import math

from experiments import compare_runs
from experiments.cli import main


def _rows(success=(0.1, 0.2), seeds=(0, 1)):
    return [
        {"env_steps": 100 * (i + 1), "variant": "piper", "seed": s, "success": x, "wall_time_s": i}
        for i, x in enumerate(success)
        for s in seeds
    ]


def test_identical_rows_agree_and_timings_are_ignored():
    a, b = _rows(), _rows()
    b[0]["wall_time_s"] = 99.0
    c = compare_runs.compare(a, b)
    assert c.first is None and c.common == 4 and (c.only_a, c.only_b) == (0, 0)
    assert c.largest == {"success": 0.0}


def test_the_first_difference_is_the_earliest_row():
    a, b = _rows(), _rows(success=(0.1, 0.25))
    c = compare_runs.compare(a, b)
    assert c.first == ((200, "piper", 0), "success", 0.2, 0.25)
    assert math.isclose(c.largest["success"], 0.05)
    assert compare_runs.compare(a, b, tolerance=0.1).first is None


def test_nan_equals_nan_but_not_a_number_and_missing_rows_count():
    a, b = _rows(success=(float("nan"), 0.2)), _rows(success=(float("nan"), 0.2))
    assert compare_runs.compare(a, b).first is None
    b[1]["success"] = 0.0
    assert compare_runs.compare(a, b).first[0] == (100, "piper", 1)
    c = compare_runs.compare(_rows(), _rows(seeds=(0,)))
    assert (c.common, c.only_a, c.only_b) == (2, 2, 0)


def _write(path, rows, gz=False):
    path.mkdir()
    name = "metrics.jsonl.gz" if gz else "metrics.jsonl"
    with (gzip.open if gz else open)(path / name, "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    return str(path)


def test_compare_command_exits_like_diff(tmp_path, capsys):
    a = _write(tmp_path / "a", _rows())
    b = _write(tmp_path / "b", _rows(), gz=True)  # the results folders keep theirs gzipped
    c = _write(tmp_path / "c", _rows(success=(0.1, 0.3)))
    assert main(["compare", a, b]) == 0
    assert "identical" in capsys.readouterr().out
    assert main(["compare", a, c]) == 1
    assert (
        "first difference at 200 env steps, piper seed 0: success 0.2 vs 0.3"
        in capsys.readouterr().out
    )
    assert main(["compare", a, str(tmp_path / "none")]) == 2
    assert "no metrics" in capsys.readouterr().err


def test_a_metric_in_one_run_only_is_a_difference():
    a, b = _rows(), _rows()
    b[0]["low_q_mean"] = -1.0
    c = compare_runs.compare(a, b)
    assert c.first == ((100, "piper", 0), "low_q_mean", None, -1.0)
    assert c.largest["low_q_mean"] == math.inf


def test_rows_without_their_key_or_repeated_are_refused(tmp_path, capsys):
    a = _write(tmp_path / "a", _rows())
    keyless = _write(tmp_path / "keyless", [{"env_steps": 100, "success": 0.1}])
    twice = _write(tmp_path / "twice", _rows() + _rows()[:1])
    assert main(["compare", a, keyless]) == 2
    assert "row 1 has no variant, seed" in capsys.readouterr().err
    assert main(["compare", a, twice]) == 2
    assert "two metrics rows for piper seed 0 at 100" in capsys.readouterr().err


def test_a_shorter_run_agrees_where_it_has_rows_but_is_not_the_same(tmp_path, capsys):
    full = _write(tmp_path / "full", _rows())
    cut = _write(tmp_path / "cut", _rows(success=(0.1,)))
    assert main(["compare", full, cut]) == 1
    out = capsys.readouterr().out
    assert "2 only in" in out and "hold different rows" in out and "identical" not in out
