"""A shot's problems as printed and logged: all of a few, the first of many and a count."""

from __future__ import annotations

from a2r.problems import Problem, clipped


def test_a_few_problems_are_shown_whole_and_many_are_cut_with_a_count():
    lines = [str(Problem("controller", f"unknown controller 'c{i}.tx'", file="curves.anim")) for i in range(25)]
    assert clipped(lines[:10]) == lines[:10]
    assert clipped(lines) == [*lines[:10], "... and 15 more (the quarantine report has them all)"]
    assert clipped(lines, most=3)[:3] == lines[:3] and clipped(lines, most=3)[3].startswith("... and 22 more")
