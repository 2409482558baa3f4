"""The package's layout as docs/architecture.md states it: stages in order, small modules, the README's table true."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "mslice"

SHARED = ("errors", "constants", "geometry", "progress", "pool", "settings", "profile")
"""Modules every stage may use, each only those before it."""

STAGES = ("slicing", "motion", "robot", "fleet", "projector", "camera", "check", "plan", "lbvs", "view", "sim", "io", "cli")
"""The pipeline's packages in order: each imports only from those before it (and the shared modules)."""

DATA = ("profiles",)
"""Packages that hold data files and no code, read through importlib.resources."""


def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py"))


def _unit(module: str) -> str:
    """The shared module or stage a dotted module name belongs to."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _rank(unit: str) -> int:
    order = ("",) + SHARED + STAGES
    return order.index(unit)


def _imports(path: Path) -> list[tuple[str, int]]:
    """The mslice modules that ``path`` imports, with the line."""
    package = list(path.relative_to(ROOT).parts[:-1])
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "mslice" or target.startswith("mslice."):
                names = [target + "." + alias.name for alias in node.names] if target.count(".") == 0 else [target]
                found += [(name, node.lineno) for name in names]
        elif isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names if alias.name.startswith("mslice")]
    return found


def test_every_module_belongs_to_a_shared_module_or_a_stage():
    units = {_unit(".".join(p.relative_to(ROOT).with_suffix("").parts)) for p in _modules()}
    assert units - {"", "__init__", "__main__"} == set(SHARED) | set(STAGES) | set(DATA)


def test_data_packages_hold_no_code():
    code = [str(p.relative_to(ROOT)) for name in DATA for p in (PACKAGE / name).glob("*.py") if p.name != "__init__.py"]
    assert code == []


def test_no_stage_imports_a_later_one():
    upward = []
    for path in _modules():
        own = _unit(".".join(path.relative_to(ROOT).with_suffix("").parts))
        if own in ("", "__init__", "__main__"):
            continue
        for target, line in _imports(path):
            other = _unit(target)
            if other not in SHARED + STAGES or other == own:
                continue
            if _rank(other) > _rank(own):
                upward.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert upward == []


def test_modules_and_functions_stay_small():
    large = []
    for path in _modules():
        text = path.read_text()
        lines = len(text.splitlines())
        if lines > 500:
            large.append(f"{path.relative_to(ROOT)}: {lines} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > 80:
                    large.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {length} lines")
    assert large == []


def test_the_readme_layout_table_lists_the_package_as_it_is():
    readme = (ROOT / "README.md").read_text()
    listed = set(re.findall(r"^\| `(mslice/[^`]*)` \|", readme, flags=re.M))
    actual = {f"mslice/{p.name}/" for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    actual |= {f"mslice/{p.name}" for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "__main__.py")}
    assert listed == actual


def test_nothing_points_outside_the_repository():
    """The package, its help texts and its docs send the reader to docs/architecture.md, not to a design note they
    do not have."""
    texts = ([p for p in _modules()] + sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "profiles").glob("*"))
             + sorted((ROOT / "bench").glob("*.py")) + [ROOT / "README.md"])
    mentions = [str(p.relative_to(ROOT)) for p in texts if re.search(r"DESIGN\.md|\.\./shared", p.read_text())]
    assert mentions == []


def test_a_robot_kind_is_named_only_in_its_module_and_the_table_of_kinds():
    """Every stage asks the Kinematics protocol: a kind's class appears in its own module alone, and the profile
    offers exactly the kinds the table builds."""
    import dataclasses

    from mslice.robot import KINDS
    from mslice.settings import RobotSettings

    kind = next(f for f in dataclasses.fields(RobotSettings) if f.name == "kind")
    assert tuple(kind.metadata["choices"]) == tuple(KINDS)
    for builder in KINDS.values():
        module = ROOT.joinpath(*builder.__module__.split(".")).with_suffix(".py")
        cls = builder.__annotations__["return"]
        named = [p.relative_to(ROOT).as_posix() for p in _modules() if p != module and re.search(rf"\b{cls}\b", p.read_text())]
        assert named == [], f"{cls} named outside {module.name}: {named}"


def test_every_tolerance_is_named():
    """No tolerance is a bare literal in the code: a small number written with an exponent appears only as the
    value of a named constant (constants.py for the shared ones, a module's top for its own) or a settings default."""
    bare = []
    for path in _modules():
        source = path.read_text()
        tree = ast.parse(source)
        named = set()
        for node in tree.body + [n for c in tree.body if isinstance(c, ast.ClassDef) for n in c.body]:
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
                named |= {id(n) for n in ast.walk(node.value)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, float) and id(node) not in named:
                text = ast.get_source_segment(source, node) or ""
                if "e-" in text.lower():
                    bare.append(f"{path.relative_to(ROOT)}:{node.lineno} {text}")
    assert bare == []


def test_io_keeps_formats_rendering_and_the_job_directory_apart():
    """A file format knows no picture and no job directory, a renderer no file format: only ``jobdir`` and
    ``readback`` compose them."""
    roles = {"formats": ("formats", "files"), "render": ("render", "files")}
    crossed = []
    for role, allowed in roles.items():
        for path in sorted((PACKAGE / "io" / role).glob("*.py")):
            for name, line in _imports(path):
                parts = name.split(".")
                if len(parts) > 2 and parts[1] == "io" and parts[2] not in allowed:
                    crossed.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert crossed == []
