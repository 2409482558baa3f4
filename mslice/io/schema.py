"""What job.json must hold, checked as user input: every field a command reads has its documented type and range.

A job directory is something people copy, edit and re-run, so its files are
input like any other: a refusal names the file and the field (``robots[1].
schedule``, say) and what is wrong with it, in one line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from ..errors import MsliceError
from .files import plain_name

SLICE_KEYS = {"format", "version", "mslice_version", "source", "placement", "profile", "part", "layer_count", "layers",
              "totals", "units", "files", "warnings", "walls_sha256"}
"""The fields ``mslice slice`` writes."""

PLAN_KEYS = {"slice_files", "robots", "plan"}
"""The fields ``mslice split`` adds."""

PATTERN_KEYS = {"pattern"}
"""The field ``mslice pattern`` adds."""

SIM_KEYS = {"simulation"}
"""The field ``mslice simulate`` adds."""


class Field:
    """One field of job.json, by its path (``plan.junctions[2].layer``): its value, checked."""

    def __init__(self, path: Path, name: str, value: Any):
        self.path, self.name, self.value = path, name, value

    def refuse(self, what: str) -> None:
        raise MsliceError(f"{self.path}: {self.name} {what}")

    def __getitem__(self, key) -> "Field":
        if isinstance(key, int):
            return Field(self.path, f"{self.name}[{key}]", self.value[key])
        if not isinstance(self.value, dict):
            self.refuse(f"must be a table (an object), got {_kind(self.value)}")
        if key not in self.value:
            raise MsliceError(f"{self.path}: {self.name}.{key} is missing" if self.name else f"{self.path}: {key} is missing")
        return Field(self.path, f"{self.name}.{key}" if self.name else key, self.value[key])

    def table(self) -> dict:
        if not isinstance(self.value, dict):
            self.refuse(f"must be a table (an object), got {_kind(self.value)}")
        return self.value

    def items(self, count: int | None = None) -> list["Field"]:
        """The entries of a list (of ``count`` of them, if given)."""
        if not isinstance(self.value, list):
            self.refuse(f"must be a list, got {_kind(self.value)}")
        if count is not None and len(self.value) != count:
            self.refuse(f"must hold {count} entries, got {len(self.value)}")
        return [self[k] for k in range(len(self.value))]

    def number(self, low: float = -math.inf, high: float = math.inf) -> float:
        value = self.value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.refuse(f"must be a finite number, got {value!r}")
        if not low <= value <= high:
            self.refuse(f"is {value:g}, outside {low:g} .. {high:g}")
        return float(value)

    def whole(self, low: int = -2**63, high: int = 2**63) -> int:
        value = self.value
        if isinstance(value, bool) or not isinstance(value, int):
            self.refuse(f"must be a whole number, got {value!r}")
        if not low <= value <= high:
            self.refuse(f"is {value}, outside {low} .. {high}")
        return value

    def text(self) -> str:
        if not isinstance(self.value, str):
            self.refuse(f"must be a string, got {self.value!r}")
        return self.value

    def file(self, files: set[str]) -> str:
        """A file of the job: a plain name the job's ``files`` list."""
        name = self.text()
        if not plain_name(name):
            self.refuse(f"'{name}' is not a plain file name")
        if name not in files:
            self.refuse(f"names '{name}', which the job's files list does not hold")
        return name


def _kind(value: Any) -> str:
    return {dict: "a table", list: "a list", str: "a string", bool: "true or false", type(None): "null"}.get(
        type(value), type(value).__name__)


def validate_job(data: Any, path: Path) -> None:
    """Refuse a job.json that does not hold what mslice wrote (see docs/job-format.md and docs/plan-format.md)."""
    job = Field(path, "", data)
    job.table()
    allowed = SLICE_KEYS | PLAN_KEYS | PATTERN_KEYS | SIM_KEYS
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise MsliceError(f"{path}: unknown field '{unknown[0]}' (a job holds {', '.join(sorted(allowed))})")
    files = {entry.text() for entry in job["files"].items()}
    for entry in job["files"].items():
        if not plain_name(entry.value):
            entry.refuse(f"'{entry.value}' is not a plain file name")
    job["mslice_version"].text()
    if "profile" not in data:
        raise MsliceError(f"{path}: profile is missing")
    source = job["source"]
    source["file"].text()
    source["sha256"].text()
    for entry in source["repairs"].items():
        entry.text()
    for row in job["placement"].items(4):
        for value in row.items(4):
            value.number()
    sha = job["walls_sha256"].text()
    if len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha):
        job["walls_sha256"].refuse("must be 64 hexadecimal digits")
    layer_count = job["layer_count"].whole(0)
    job["layers"].items(layer_count)
    _each(job["warnings"], lambda w: (w["layer"].whole(0), w["x"].number(), w["y"].number(), w["message"].text()))
    if set(PLAN_KEYS) & set(data):
        _validate_plan(job, files, layer_count)
    if "pattern" in data:
        pattern = job["pattern"]
        pattern["frames"].whole(1)
        pattern["frame_rate"].number(0.0)
    if "simulation" in data:
        simulation = job["simulation"]
        simulation["report"].file(files)
        simulation["mode"].text()
        simulation["seed"].whole()
        for name in ("runs", "pictures"):
            for entry in simulation[name].items():
                entry.file(files)
        if "robots" in data and len(simulation["runs"].value) != len(data["robots"]):
            simulation["runs"].refuse(f"lists {len(simulation['runs'].value)} runs for {len(data['robots'])} robots")


def _validate_plan(job: Field, files: set[str], layer_count: int) -> None:
    """The fields ``mslice split`` adds: the slice's files, every robot's entry and the plan's summary."""
    for entry in job["slice_files"].items():
        entry.file(files)
    robots = job["robots"].items()
    if not robots:
        job["robots"].refuse("is empty: a plan has at least one robot")
    for number, robot in enumerate(robots, start=1):
        if robot["robot"].whole() != number:
            robot["robot"].refuse(f"is {robot['robot'].value}, where robot {number} comes")
        for name in ("schedule", "pattern", "gcode"):
            robot[name].file(files)
        robot["samples"].whole(1)
        robot["print_time"].number(0.0)
        colour = robot["pattern_colour"].items(3)
        for value in colour:
            value.whole(0, 255)
    plan = job["plan"]
    if plan["robot_count"].whole() != len(robots):
        plan["robot_count"].refuse(f"is {plan['robot_count'].value}, but robots lists {len(robots)}")
    plan["makespan"].number(0.0)
    plan["sample_rate"].number(0.0)
    plan["frame_rate"].number(0.0)
    for value in plan["pattern_offset"].items(2):
        value.number()
    _each(plan["junctions"], lambda j: (j["layer"].whole(0, layer_count - 1), [v.number() for v in j["at"].items(2)],
                                        j["overlap"].number(0.0),
                                        [r.whole(1, len(robots)) for r in j["robots"].items(2)]))
    _each(plan["edge_pass_gaps"], lambda g: (g["layer"].whole(0, layer_count - 1), g["left_out"].number(0.0)))
    if "single_robot" in plan.table():
        key = plan["single_robot"]["key"].text()
        if len(key) != 64 or any(c not in "0123456789abcdef" for c in key):
            plan["single_robot"]["key"].refuse("must be 64 hexadecimal digits")
        plan["single_robot"]["time"].number(0.0)


def _each(field: Field, check: Callable[[Field], Any]) -> None:
    for entry in field.items():
        check(entry)
