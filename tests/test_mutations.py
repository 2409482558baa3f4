"""Random damage to a planned job directory, file by file: every outcome is a clean refusal, a check that fails with
its violations, or a pass of a plan still within every invariant; never an internal error, never a traceback."""

from __future__ import annotations

import json
import math
import re
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mslice.cli import main

from conftest import PROGRESS

MUTATIONS = 500
"""Mutations tried per file kind."""

EXAMPLES = settings(max_examples=MUTATIONS, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

GARBAGE = ["nan", "-nan", "inf", "-inf", "", " ", "abc", "1e400", "0x10", "1,2", "--1", "1..2", "\u00e9", "None", "1e-400"]
"""Values a hand, an editor or a broken copy may leave in a cell."""


@pytest.fixture(scope="module")
def work(tiny_plan, tmp_path_factory):
    """A copy of the tiny plan whose files each example changes and puts back."""
    job = tmp_path_factory.mktemp("mutations") / "tiny.job"
    shutil.copytree(tiny_plan, job)
    return job


def outcome(job) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, ["check", str(job)])
    return result.exit_code, result.stdout, result.stderr


def assert_clean(code: int, stdout: str, stderr: str) -> None:
    """Exit 0, or exit 1 with one error line (after the violations, if the checker found them); nothing else."""
    assert code in (0, 1), (code, stderr)
    assert "Traceback" not in stdout + stderr and "internal error" not in stderr
    errors = [line for line in stderr.splitlines() if line and not PROGRESS.match(line)]
    if code == 0:
        assert errors == [] and "all invariants hold" in stdout
        return
    assert len(errors) == 1 and errors[0].startswith("mslice: error: "), errors
    if "failing samples" in errors[0]:
        assert re.search(r"^invariant \d \(", stdout, flags=re.M), stdout


def must_fail(code: int, stdout: str, stderr: str) -> None:
    assert_clean(code, stdout, stderr)
    assert code == 1


def mutated(job, name: str, text: str, check) -> None:
    """Run the check with file ``name`` holding ``text``, then put the file back; ``check(code, stdout, stderr)``."""
    path = job / name
    original = path.read_bytes()
    try:
        path.write_text(text, encoding="utf-8", errors="surrogateescape")
        check(*outcome(job))
    finally:
        path.write_bytes(original)


SCHEDULE_TOLERANCE = {"t": 1e-6, "x": 1e-3, "y": 1e-3, "theta": 1e-5, "phi": 1e-5, "nozzle_x": 1e-3, "nozzle_y": 1e-3}
"""Columns that the controller cannot run differently from the rest of the row: a change of a single cell by more
than this breaks the tick or the agreement of nozzle, pose and arm (invariant 1), so the check must fail."""


@st.composite
def row_damage(draw, rows: int):
    """A structural change to a CSV of ``rows`` data rows: rows deleted, repeated, swapped, a blank line, cut short."""
    kind = draw(st.sampled_from(["delete", "repeat", "swap", "blank", "truncate"]))
    first = draw(st.integers(1, rows))
    count = draw(st.integers(1, 60))
    cut = draw(st.integers(1, 400))
    return kind, first, count, cut


def damage_rows(text: str, damage) -> str:
    kind, first, count, cut = damage
    lines = text.splitlines(keepends=True)
    first = min(first, len(lines) - 1)
    if kind == "delete":
        return "".join(lines[:first] + lines[first + count:])
    if kind == "repeat":
        return "".join(lines[:first + 1] + [lines[first]] + lines[first + 1:])
    if kind == "swap":
        other = min(first + count, len(lines) - 1)
        if other == first:
            other = first - 1 if first > 1 else first + 1
        lines[first], lines[other] = lines[other], lines[first]
        return "".join(lines)
    if kind == "blank":
        return "".join(lines[:first] + ["\n"] + lines[first:])
    return text[:max(1, len(text) - cut)]


@st.composite
def cell_damage(draw, rows: int, columns: int):
    """One cell changed: garbage, or a number moved by a step from a micrometre to a metre."""
    row = draw(st.integers(1, rows))
    column = draw(st.integers(0, columns - 1))
    if draw(st.booleans()):
        return row, column, draw(st.sampled_from(GARBAGE)), None
    step = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** draw(st.floats(-7.0, 3.0))
    return row, column, None, step


def damage_cell(text: str, damage) -> tuple[str, str, float | None]:
    """The text with one cell changed; the column's name and the change (None: not a number moved)."""
    row, column, garbage, step = damage
    lines = text.splitlines(keepends=True)
    row = min(row, len(lines) - 1)
    names = lines[0].strip().split(",")
    cells = lines[row].rstrip("\n").split(",")
    if garbage is not None:
        change = None
        try:
            value, new = float(cells[column]), float(garbage)
            if math.isfinite(new):
                change = new - value
        except ValueError:
            pass
        cells[column] = garbage
    else:
        try:
            value = float(cells[column])
        except ValueError:
            cells[column] = str(step)
            change = None
        else:
            cells[column] = repr(value + step)
            change = step
    lines[row] = ",".join(cells) + "\n"
    return "".join(lines), names[column], change


@pytest.fixture(scope="module")
def schedule(work):
    return (work / "robot1.schedule.csv").read_text()


@pytest.fixture(scope="module")
def track(work):
    return (work / "robot1.pattern.csv").read_text()


def damage_csv(work, name: str, text: str, tolerances: dict, data) -> None:
    """Rows moved about (the check must fail), or one cell changed: garbage must fail, a number moved beyond its
    column's tolerance must fail, anything else may pass if every invariant still holds."""
    rows = text.count("\n") - 1
    if data.draw(st.booleans()):
        mutated(work, name, damage_rows(text, data.draw(row_damage(rows))), must_fail)
        return
    damage = data.draw(cell_damage(rows, text.split("\n", 1)[0].count(",") + 1))
    changed, column, change = damage_cell(text, damage)
    tolerance = tolerances.get(column)
    if name.endswith("schedule.csv") and column == "t" and damage[0] >= rows:
        # The last row's time is the schedule's end: job.json keeps it to a millisecond.
        tolerance = 1e-3

    def check(code, stdout, stderr):
        assert_clean(code, stdout, stderr)
        if change is None:
            assert code == 1, column
        elif tolerance is not None and abs(change) > tolerance:
            assert code == 1, (column, change)

    mutated(work, name, changed, check)


@given(data=st.data())
@EXAMPLES
def test_schedule_damage_is_refused_or_failed(work, schedule, data):
    damage_csv(work, "robot1.schedule.csv", schedule, SCHEDULE_TOLERANCE, data)


TRACK_TOLERANCE = {"frame": 0.5, "t": 1e-6, "x": 0.02, "y": 0.02, "theta": 2e-3, "u": 0.6, "v": 0.6, "angle": 2e-3}
"""Every column of a pattern track is its schedule's pose on the clock: a change beyond this must fail the check."""


@given(data=st.data())
@EXAMPLES
def test_pattern_track_damage_is_refused_or_failed(work, track, data):
    damage_csv(work, "robot1.pattern.csv", track, TRACK_TOLERANCE, data)


def json_paths(value, prefix=()):
    """Every place in a JSON value: (path of keys and indices, the value there)."""
    yield prefix, value
    if isinstance(value, dict):
        for key, item in value.items():
            yield from json_paths(item, prefix + (key,))
    elif isinstance(value, list):
        for index, item in enumerate(value[:6]):
            yield from json_paths(item, prefix + (index,))


REPLACEMENTS = [None, True, 0, -1, 7, 1.5, -1e300, "", "x", "../escape", [], [1, 2], {}, {"a": 1}, "NaN"]
"""Values of every JSON type (and a few of the right type but wrong sense) put in place of a field."""


@st.composite
def json_damage(draw, document):
    places = [p for p, _ in json_paths(document) if p]
    path = draw(st.sampled_from(places))
    kind = draw(st.sampled_from(["replace", "delete", "add", "nan"]))
    value = draw(st.sampled_from(REPLACEMENTS))
    return path, kind, value


def damage_json(document, damage) -> str:
    path, kind, value = damage
    copy = json.loads(json.dumps(document))
    parent = copy
    for key in path[:-1]:
        parent = parent[key]
    last = path[-1]
    if kind == "delete":
        del parent[last]
    elif kind == "add" and isinstance(parent, dict):
        parent[f"{last}_extra"] = value
    elif kind == "add":
        parent.insert(last, value)
    elif kind == "nan":
        parent[last] = math.nan
    else:
        parent[last] = value
    return json.dumps(copy, allow_nan=True)


@given(data=st.data())
@EXAMPLES
def test_job_json_damage_is_refused_cleanly(work, data):
    document = json.loads((work / "job.json").read_text())
    mutated(work, "job.json", damage_json(document, data.draw(json_damage(document))), assert_clean)


@given(data=st.data())
@EXAMPLES
def test_walls_json_damage_is_refused_cleanly(work, data):
    """Walls edited by hand: the digest refuses them; with the digest edited to match, the walls themselves are
    checked, and the plan against them."""
    import hashlib

    document = json.loads((work / "walls.json").read_text())
    text = damage_json(document, data.draw(json_damage(document)))
    if not data.draw(st.booleans()):
        mutated(work, "walls.json", text, must_fail)
        return
    record = json.loads((work / "job.json").read_text())
    record["walls_sha256"] = hashlib.sha256(text.encode("utf-8", "surrogateescape")).hexdigest()
    job_path = work / "job.json"
    original = job_path.read_bytes()
    try:
        job_path.write_text(json.dumps(record))
        mutated(work, "walls.json", text, assert_clean)
    finally:
        job_path.write_bytes(original)


def test_the_untouched_plan_still_checks_clean(work):
    code, stdout, stderr = outcome(work)
    assert code == 0 and "all invariants hold" in stdout
    assert np.isfinite(np.loadtxt(work / "robot1.schedule.csv", delimiter=",", skiprows=1, usecols=range(11))).all()


def test_the_checker_reports_the_same_on_any_number_of_workers(tiny_plan):
    """A plan broken in several invariants at once: the same violations, in the same order, on one worker or two."""
    from mslice.check.checker import check_plan
    from mslice.io.readback import read_plan
    from mslice.projector.pattern import pattern_params

    stored = read_plan(tiny_plan)
    traj = stored.trajectories[0]
    printing = np.flatnonzero(traj.extruding == 1)
    middle = int(printing[len(printing) // 2])
    traj.v[middle:middle + 5] = 99.0
    traj.nozzle_x[middle + 40] += 5.0
    stored.tracks[0].x[len(stored.tracks[0].x) // 3] += 50.0
    reports = [check_plan(stored.trajectories, stored.walls, stored.params(), stored.tracks,
                          pattern_params(stored.profile), jobs) for jobs in (1, 2)]
    assert not reports[0].ok and len({v.invariant for v in reports[0].violations}) >= 3
    assert [str(v) for v in reports[0].violations] == [str(v) for v in reports[1].violations]
    assert reports[0].counts == reports[1].counts and list(reports[0].counts) == sorted(reports[0].counts)
