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
