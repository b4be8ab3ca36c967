"""Two readings of where the obstacles live, compared run by run (``readings``), and how the
body overlaps obstacles in a rendered-only study (``overlaps``).

``readings --study A.csv --against B.csv`` pairs the runs of two studies of the same panel
(the same point and seed: the same scenario, start and initial posture) and says, for every
collision rule of :data:`~experiments.study.panels.RULES`, how many reach the goal without a
collision by that rule in each, in both, in only one and in neither, with the exact McNemar
p of the discordant pairs. A run counts as a goal under a rule when it reached the goal and
the rule never held (:func:`~experiments.study.panels.classify`); a row that cannot tell (an
older csv without the rule's column) leaves its pair out of that rule's line.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from experiments.study.panels import RULES, classify
from experiments.study.plumbing import exact_mcnemar, num, read_rows

#: the rules compared, the runs' own stop rule first
RULE_ORDER = ("contact_or_touch", "camera_margin", "body_overlap")


def run_key(row: dict) -> tuple[str, str, str]:
    """What pairs two studies' runs: candidate-free (point, start, seed)."""
    return row.get("point", ""), row.get("start", ""), str(row.get("seed", ""))


def paired_readings(rows_a: list[dict], rows_b: list[dict], rule: str) -> dict:
    """Per ``rule``: the pairs both rows can judge, goals in each, both, only the first, only
    the second, neither, and the exact McNemar p."""
    a = {run_key(r): classify(r, rule) for r in rows_a}
    b = {run_key(r): classify(r, rule) for r in rows_b}
    common = [k for k in sorted(set(a) & set(b)) if "unknown" not in (a[k], b[k])]
    goal_a = {k for k in common if a[k] == "goal"}
    goal_b = {k for k in common if b[k] == "goal"}
    only_a, only_b = len(goal_a - goal_b), len(goal_b - goal_a)
    both = len(goal_a & goal_b)
    return {
        "pairs": len(common),
        "goal_first": len(goal_a),
        "goal_second": len(goal_b),
        "both": both,
        "only_first": only_a,
        "only_second": only_b,
        "neither": len(common) - both - only_a - only_b,
        "p": exact_mcnemar(only_a, only_b),
    }


def readings_table(rows_a: list[dict], rows_b: list[dict], name_a: str, name_b: str) -> str:
    """The markdown table of :func:`paired_readings` for every rule."""
    lines = [
        f"| rule | pairs | goal {name_a} | goal {name_b} | both | only {name_a} | "
        f"only {name_b} | neither | McNemar p |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for rule in RULE_ORDER:
        r = paired_readings(rows_a, rows_b, rule)
        if not r["pairs"]:
            lines.append(f"| {RULES[rule]} | 0 | - | - | - | - | - | - | - |")
            continue
        lines.append(
            f"| {RULES[rule]} | {r['pairs']} | {r['goal_first']} | {r['goal_second']} | "
            f"{r['both']} | {r['only_first']} | {r['only_second']} | {r['neither']} | "
            f"{r['p']:.3g} |"
        )
    return "\n".join(lines)


def overlap_summary(rows: list[dict]) -> str:
    """The body-overlap figures of a study's goal runs: how many overlapped an obstacle, and
    the median and largest depth [m] and duration [s] among those."""
    goals = [r for r in rows if r.get("outcome") == "goal_reached"]
    known = [r for r in goals if str(r.get("body_overlap", "")).lower() in ("true", "false")]
    hit = [r for r in known if str(r["body_overlap"]).lower() == "true"]
    if not known:
        return f"{len(goals)} goal runs, none of their rows reports body_overlap"
    text = f"{len(hit)} of {len(known)} goal runs had a link inside an obstacle"
    if hit:
        depth = [float(r["body_overlap_max_m"]) for r in hit]
        duration = [float(r["body_overlap_s"]) for r in hit]
        text += (
            f": deepest {num(statistics.median(depth))} m median, {num(max(depth))} m at most; "
            f"for {num(statistics.median(duration))} s median, {num(max(duration))} s at most"
        )
    return text


def one_candidate(rows: list[dict], candidate: str | None, path: Path) -> list[dict]:
    """``rows`` of ``candidate`` (all of them if None); exits with one line if two rows then
    share a run key (a csv of several candidates needs ``--candidate``)."""
    if candidate is not None:
        rows = [r for r in rows if r.get("candidate") == candidate]
    keys = [run_key(r) for r in rows]
    if len(set(keys)) != len(keys):
        found = sorted({r.get("candidate", "") for r in rows})
        raise SystemExit(f"{path}: several runs per point and seed; give --candidate {found[0]}")
    return rows


def study_name(path: Path) -> str:
    """A study's name from its csv: ``<study>/results.csv`` or ``docs/reproduction/<study>.csv``."""
    return path.parent.name if path.stem == "results" else path.stem


def cmd_readings(args) -> None:
    rows_a = one_candidate(read_rows(args.study), args.candidate, args.study)
    rows_b = one_candidate(read_rows(args.against), args.candidate, args.against)
    print(readings_table(rows_a, rows_b, study_name(args.study), study_name(args.against)))


def cmd_overlaps(args) -> None:
    print(overlap_summary(read_rows(args.study)))


def add_readings(sub) -> None:
    p = sub.add_parser("readings", help="two studies' runs paired, per collision rule")
    p.add_argument("--study", type=Path, required=True, help="a study's results.csv")
    p.add_argument("--against", type=Path, required=True, help="another study's results.csv")
    p.add_argument("--candidate", help="only this candidate's rows of both csvs")
    p.set_defaults(func=cmd_readings)


def add_overlaps(sub) -> None:
    p = sub.add_parser("overlaps", help="how the body overlaps obstacles in a study's goal runs")
    p.add_argument("--study", type=Path, required=True, help="a study's results.csv")
    p.set_defaults(func=cmd_overlaps)
