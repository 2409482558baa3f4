"""What a user installs: the wheel ships every module and data file, and every command runs from the install,
outside the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import EXAMPLES, FAST

ROOT = Path(__file__).resolve().parent.parent


def _package_files() -> set[str]:
    """Every file of the package in the checkout, as the wheel names it: tracked files where git knows them."""
    if (ROOT / ".git").exists() and shutil.which("git"):
        listed = subprocess.run(["git", "ls-files", "-z", "mslice"], cwd=ROOT, capture_output=True, check=True)
        names = {name for name in listed.stdout.decode().split("\0") if name}
    else:
        names = {str(p.relative_to(ROOT)) for p in (ROOT / "mslice").rglob("*") if p.is_file()}
    return {name for name in names if "__pycache__" not in name}


def test_the_wheel_ships_every_module_and_data_file(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for name in _package_files():
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / name, source / name)
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                            "-w", str(tmp_path / "dist"), str(source)], capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr
    wheel, = (tmp_path / "dist").glob("mslice-*.whl")
    shipped = {name for name in zipfile.ZipFile(wheel).namelist() if not name.split("/")[0].endswith(".dist-info")}
    expected = _package_files()
    assert {name for name in expected if name.endswith(".py")} >= {"mslice/sim/__init__.py", "mslice/cli/__init__.py"}
    assert {name for name in expected if name.endswith(".toml")} >= {"mslice/profiles/prototype.toml"}
    assert shipped == expected
    entry_points = zipfile.ZipFile(wheel).read(next(n for n in zipfile.ZipFile(wheel).namelist()
                                                    if n.endswith("entry_points.txt"))).decode()
    assert "mslice = mslice.cli:run" in entry_points


def _mslice(tmp_path: Path):
    script = Path(sys.executable).with_name("mslice")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "mslice"]

    def run(*args: str) -> subprocess.CompletedProcess:
        done = subprocess.run(command + list(args), cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, f"mslice {' '.join(args)}: {done.stderr}"
        assert "Traceback" not in done.stderr and "Warning" not in done.stderr, done.stderr
        return done

    return run


def test_every_command_runs_from_the_install_outside_the_checkout(tmp_path):
    """The README's commands in a real process in a folder of their own. Under CI (MSLICE_TEST_INSTALLED=1) mslice
    must also come from the installed package, not from this checkout."""
    found = subprocess.run([sys.executable, "-c", "import mslice, mslice.sim, mslice.profiles; print(mslice.__file__)"],
                           cwd=tmp_path, capture_output=True, text=True, check=True).stdout.strip()
    if os.environ.get("MSLICE_TEST_INSTALLED"):
        assert not Path(found).resolve().is_relative_to(ROOT / "mslice"), f"mslice imported from the checkout: {found}"
    shutil.copy(EXAMPLES / "rectangle.stl", tmp_path / "rectangle.stl")
    run = _mslice(tmp_path)
    run("slice", "rectangle.stl", "-q", *FAST)
    run("split", "rectangle.job", "-n", "2", "-q", "--no-previews")
    assert "all invariants hold" in run("check", "rectangle.job").stdout
    run("pattern", "rectangle.job", "-q")
    run("simulate", "rectangle.job", "-q")
    run("view", "rectangle.job", "-q")
    job = tmp_path / "rectangle.job"
    assert {"robot1.schedule.csv", "robot2.schedule.csv", "pattern.mp4", "sim.json", "robot2.sim.csv",
            "view.html"} <= set(os.listdir(job))
    run("lbvs", "plan", "-o", "cal.run", "-q", "--duration", "20", "--dots", "2000")
    run("lbvs", "synth", "cal.run", "-q")
    trained = run("lbvs", "train", "cal.run/recording.npz", "-o", "robot.lbvs.npz", "-q", "--epochs", "1")
    assert "(default)" in trained.stdout
    run("lbvs", "show", "robot.lbvs.npz")
    assert (tmp_path / "robot.lbvs.png").stat().st_size > 1000


@pytest.mark.skipif(not os.environ.get("MSLICE_TEST_INSTALLED"), reason="only where the tests run against an install")
def test_the_tests_import_the_installed_package():
    import mslice

    assert not Path(mslice.__file__).resolve().is_relative_to(ROOT / "mslice"), mslice.__file__
