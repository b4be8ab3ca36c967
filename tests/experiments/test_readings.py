"""Two readings of where the obstacles live, paired run by run per collision rule, and the
body-overlap figures of a rendered-only study (experiments/study/readings.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from experiments.study.readings import (  # noqa: E402
    one_candidate,
    overlap_summary,
    paired_readings,
)


def row(point, seed, outcome, clearance=1.0, **rules):
    base = {"candidate": "c", "point": point, "start": "", "seed": str(seed), "outcome": outcome}
    base["min_camera_clearance_m"] = str(clearance)
    return {**base, **{k: str(v) for k, v in rules.items()}}


def test_pairs_count_goals_per_rule():
    # rendered: the runs report every rule; physical (an older csv): outcome and clearance only
    rendered = [
        row("S1", 0, "collision", -0.01, camera_touch=True, camera_margin=True, body_overlap=True),
        row(
            "S2", 0, "goal_reached", 0.3, camera_touch=False, camera_margin=True, body_overlap=False
        ),
        row(
            "S3", 0, "goal_reached", 0.7, camera_touch=False, camera_margin=False, body_overlap=True
        ),
    ]
    physical = [
        row("S1", 0, "collision", 0.2, collided_with="contact"),
        row("S2", 0, "collision", 0.4, collided_with="contact"),
        row("S3", 0, "goal_reached", 0.6),
    ]
    touch = paired_readings(rendered, physical, "contact_or_touch")
    assert (touch["pairs"], touch["goal_first"], touch["goal_second"]) == (3, 2, 1)
    assert (touch["both"], touch["only_first"], touch["only_second"], touch["neither"]) == (
        1,
        1,
        0,
        1,
    )
    assert touch["p"] == pytest.approx(1.0)
    margin = paired_readings(rendered, physical, "camera_margin")
    assert (margin["goal_first"], margin["goal_second"], margin["both"]) == (1, 1, 1)
    # the older physical csv has no body_overlap column: a contact that ended a run is one
    overlap = paired_readings(rendered, physical, "body_overlap")
    assert (overlap["pairs"], overlap["goal_first"], overlap["goal_second"]) == (3, 1, 1)
    assert (overlap["both"], overlap["only_first"], overlap["only_second"]) == (0, 1, 1)
    # a row that reports the reading but not the rule cannot be judged by it
    unknown = [{**rendered[0], "obstacles": "rendered", "body_overlap": ""}]
    assert paired_readings(unknown, physical, "body_overlap")["pairs"] == 0
    assert paired_readings(rendered, rendered, "body_overlap")["goal_first"] == 1


def test_several_candidates_need_one_named():
    rows = [row("S1", 0, "goal_reached"), {**row("S1", 0, "collision"), "candidate": "d"}]
    with pytest.raises(SystemExit, match="--candidate"):
        one_candidate(rows, None, Path("x.csv"))
    assert [r["outcome"] for r in one_candidate(rows, "d", Path("x.csv"))] == ["collision"]


def test_overlap_summary_of_the_goal_runs():
    rows = [
        {
            **row("a", 0, "goal_reached"),
            "body_overlap": "True",
            "body_overlap_max_m": "0.1",
            "body_overlap_s": "2.0",
        },
        {
            **row("b", 0, "goal_reached"),
            "body_overlap": "True",
            "body_overlap_max_m": "0.3",
            "body_overlap_s": "6.0",
        },
        {
            **row("c", 0, "goal_reached"),
            "body_overlap": "False",
            "body_overlap_max_m": "0.0",
            "body_overlap_s": "0.0",
        },
        {
            **row("d", 0, "collision"),
            "body_overlap": "True",
            "body_overlap_max_m": "0.9",
            "body_overlap_s": "1.0",
        },
    ]
    assert overlap_summary(rows) == (
        "2 of 3 goal runs had a link inside an obstacle: deepest 0.20 m median, 0.30 m at most;"
        " for 4.00 s median, 6.00 s at most"
    )
    assert overlap_summary([row("a", 0, "goal_reached")]).endswith("reports body_overlap")
