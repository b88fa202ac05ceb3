"""swingup.app.output: result folders made up front and removed again on failure, atomic
files.  No JAX: the whole file takes well under a second."""

from __future__ import annotations

import json
import math
import re

import pytest

from swingup.app.output import (
    atomic_open,
    check_output_file,
    default_dir,
    fresh_dir,
    output_dir,
    removed_if_failed,
    write_json,
)
from swingup.errors import ConfigError


def test_atomic_write_leaves_nothing_when_interrupted(tmp_path):
    target = tmp_path / "metrics.json"
    with pytest.raises(KeyboardInterrupt):
        with atomic_open(target, "w") as fh:
            fh.write('{"half": ')
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_keeps_the_old_file_when_interrupted(tmp_path):
    target = tmp_path / "summary.md"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as fh:
            fh.write("new")
            raise RuntimeError
    assert target.read_text() == "old" and list(tmp_path.iterdir()) == [target]


def test_write_json_is_strict(tmp_path):
    write_json(tmp_path / "a.json", {"x": math.inf, "y": [1.0, math.nan], 3: "z"})
    assert json.loads((tmp_path / "a.json").read_text()) == {"x": None, "y": [1.0, None], "3": "z"}


def test_fresh_dir_numbers_taken_names(tmp_path):
    base = tmp_path / "runs" / "plan"
    assert fresh_dir(base) == base
    base.mkdir(parents=True)
    assert fresh_dir(base) == tmp_path / "runs" / "plan-2"
    (tmp_path / "runs" / "plan-2").mkdir()
    assert fresh_dir(base) == tmp_path / "runs" / "plan-3"


def test_default_dir_is_under_runs_with_a_timestamp():
    path = default_dir("sweep-paper")
    assert path.parent.name == "runs" and re.fullmatch(r"sweep-paper-\d{8}-\d{6}", path.name)


def test_removed_if_failed_removes_only_new_empty_folders(tmp_path):
    (tmp_path / "kept").mkdir()
    with pytest.raises(KeyboardInterrupt):
        with removed_if_failed(tmp_path / "kept" / "new" / "deeper", tmp_path / "full"):
            (tmp_path / "kept" / "new" / "deeper").mkdir(parents=True)
            (tmp_path / "full").mkdir()
            (tmp_path / "full" / "result.csv").write_text("1")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full", "kept"]
    assert list((tmp_path / "kept").iterdir()) == []


def test_output_dir_is_made_up_front_and_kept_on_success(tmp_path):
    with output_dir(None, tmp_path / "runs" / "run") as out:
        assert out == tmp_path / "runs" / "run" and out.is_dir()
    assert out.is_dir()
    with pytest.raises(ValueError):
        with output_dir(tmp_path / "new" / "run", tmp_path / "unused"):
            raise ValueError
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_check_output_file_rejects_a_folder(tmp_path):
    with pytest.raises(ConfigError, match="is a directory"):
        check_output_file(tmp_path, "--json file")
    assert check_output_file(tmp_path / "sub" / "a.json", "--json file").parent.is_dir()
