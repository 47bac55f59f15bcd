"""scalars.csv of a run (unimax/learning/run_log.py): every logged key keeps its column, across resumes."""

from __future__ import annotations

import csv
import math

from unimax.learning.run_log import RunLog, read_scalars


def test_a_key_first_logged_after_a_resume_gets_its_column(tmp_path):
    log = RunLog(tmp_path, total_samples=100, tensorboard=False, quiet=True)
    log.scalars(10, {"style_reward": 0.5})
    log.scalars(20, {"style_reward": 0.6})
    log.close()
    resumed = RunLog(tmp_path, total_samples=100, initial_samples=20, tensorboard=False, quiet=True)
    resumed.scalars(30, {"style_reward": 0.7, "travel_reward": 0.1})  # a reward term switched on at the resume
    resumed.scalars(40, {"style_reward": 0.8, "travel_reward": 0.2})
    resumed.close()
    with open(tmp_path / "scalars.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["samples"] for r in rows] == ["10", "20", "30", "40"]
    assert [r["travel_reward"] for r in rows] == ["", "", "0.1", "0.2"]
    cols = read_scalars(tmp_path / "scalars.csv")
    assert cols["style_reward"] == [0.5, 0.6, 0.7, 0.8]
    assert math.isnan(cols["travel_reward"][0]) and cols["travel_reward"][2:] == [0.1, 0.2]
