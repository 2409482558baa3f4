"""Profiles: defaults, inheritance, overrides and every kind of refusal."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from mslice.errors import MsliceError
from mslice.profile import Profile, bundled_profiles, key_specs, load_profile

DOCS = Path(__file__).resolve().parent.parent / "docs" / "profiles.md"


def test_prototype_file_lists_every_key_at_its_declared_default():
    profile = load_profile("prototype")
    defaults = Profile(name="", description="").as_dict()
    resolved = profile.as_dict()
    for spec in key_specs():
        value, default = resolved[spec.section][spec.name], defaults[spec.section][spec.name]
        if isinstance(default, float):
            assert math.isclose(value, default, rel_tol=1e-6), spec.name
        elif isinstance(default, list):
            assert np.allclose(np.array(value, float), np.array(default, float), rtol=1e-6), spec.name
        else:
            assert value == default, spec.name
    text = (Path(__file__).resolve().parent.parent / "profiles" / "prototype.toml").read_text()
    assert all(re.search(rf"^{s.name} = ", text, re.M) for s in key_specs())


def test_the_prototype_is_the_reference_machine():
    p = load_profile("prototype")
    assert p.robot.max_speed == 25.0 and p.robot.max_angular_speed == 0.05
    assert p.print.bead_width == 1.0 and p.print.walls == 2
    assert p.projector.resolution == (800, 600)
    xs = [c[0] for c in p.projector.floor_corners]
    ys = [c[1] for c in p.projector.floor_corners]
    assert (max(xs) - min(xs), max(ys) - min(ys)) == (2440.0, 1820.0)


def test_bundled_profiles_inherit_and_override():
    assert {"prototype", "fine", "peer-compare"} <= set(bundled_profiles())
    fine = load_profile("fine")
    assert fine.print.bead_width == 0.45 and fine.print.layer_height == 0.2
    assert fine.robot == load_profile("prototype").robot


def test_command_line_overrides_win():
    p = load_profile("fine", {"print.walls": 4, "robot.clearance": 30})
    assert p.print.walls == 4 and p.robot.clearance == 30.0
    assert isinstance(p.robot.clearance, float)


def write(tmp_path, text: str) -> str:
    path = tmp_path / "mine.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[print]\nlayer_heigth = 0.3\n", r"mine.toml: \[print\] unknown key 'layer_heigth' \(did you mean 'layer_height'\?\)"),
        ("[printer]\nwalls = 2\n", r"mine.toml: unknown section or key 'printer'"),
        ("[print]\nwalls = 2.5\n", r"mine.toml: \[print\] walls: expected a whole number, got 2.5"),
        ("[print]\nbead_width = 'wide'\n", r"mine.toml: \[print\] bead_width: expected a finite number in mm, got 'wide'"),
        ("[print]\nbead_width = -1.0\n", r"mine.toml: \[print\] bead_width: -1 mm must be more than 0 mm"),
        ("[robot]\nmax_speed = 1e9\n", r"mine.toml: \[robot\] max_speed: 1e\+09 mm/s is above the most allowed, 10000 mm/s"),
        ("[print]\nseam = 'front'\n", r"mine.toml: \[print\] seam: 'front' is not one of aligned, nearest, rear, random"),
        ("[robot]\narm_pivot = [1.0]\n", r"mine.toml: \[robot\] arm_pivot: expected 2 values, got 1"),
        ("[print]\nlayer_height = 2.0\n", r"mine.toml: \[print\] layer heights must not exceed bead_width"),
        ("[robot]\narm_reach = 100.0\n", r"mine.toml: \[robot\] arm_reach \(100 mm\) must put the nozzle outside the base"),
        ("inherits = 'nonexistent'\n", r"nonexistent: no such profile"),
        ("[print\nwalls = 2\n", r"mine.toml: not valid TOML"),
    ],
)
def test_bad_profiles_name_file_section_and_key(tmp_path, text, message):
    with pytest.raises(MsliceError, match=message):
        load_profile(write(tmp_path, text))


def test_bad_override_names_the_key():
    with pytest.raises(MsliceError, match=r"command line: \[print\] walls: 0 is below the least allowed, 1"):
        load_profile("prototype", {"print.walls": 0})
    with pytest.raises(MsliceError, match=r"command line: 'walls' is not section.key"):
        load_profile("prototype", {"walls": 3})


def test_inheritance_from_a_file(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text("inherits = 'fine'\n[print]\nwalls = 3\n")
    child = tmp_path / "child.toml"
    child.write_text(f"inherits = '{base}'\n[print]\nseam = 'rear'\n")
    p = load_profile(str(child))
    assert (p.print.walls, p.print.seam, p.print.bead_width) == (3, "rear", 0.45)
    loop = tmp_path / "loop.toml"
    loop.write_text(f"inherits = '{loop}'\n")
    with pytest.raises(MsliceError, match="inherit from each other in a circle"):
        load_profile(str(loop))


def test_docs_list_every_key_with_unit_and_default():
    text = DOCS.read_text()
    for spec in key_specs():
        assert re.search(rf"\| `{spec.name}` \| {re.escape(spec.unit or '-')} \|", text), spec.name
