"""The dependency rule (docs/architecture.md), checked on every module's imports (their AST, functions' too).

    offroad_types, dataset_format, config_settings
        <-  sim, planner, vehicle_link  <-  tools/<family>/  <-  tools/<entry point>.py

`planner` imports neither sim, vehicle_link nor tools; `sim` and `vehicle_link` never import tools or
planner, and only vehicle_link/sim.py imports sim; offroad_types, dataset_format and config_settings import
no project package. In tools/, every top-level module is an entry point (`python -m tools.<name>`): entry points
never import each other, and the library subpackages never import an entry point.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = ("offroad_types", "dataset_format", "config_settings", "sim", "planner", "vehicle_link", "tools")
BASE = {"offroad_types", "dataset_format", "config_settings"}
MAY_IMPORT = {  # package -> the project packages its modules may import
    "offroad_types": set(),
    "dataset_format": set(),
    "config_settings": set(),
    "sim": BASE | {"sim"},
    "planner": BASE | {"planner"},
    "vehicle_link": BASE | {"vehicle_link"},
    "tools": set(PROJECT),
}
SIM_VEHICLE = "vehicle_link/sim.py"  # the one vehicle that runs the sim in-process
ENTRY_POINTS = sorted(p.stem for p in (ROOT / "tools").glob("*.py") if p.stem != "__init__")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> list[str]:
    """Every module `path` imports, anywhere in it; `from a import b` counts as a.b too (b may be a module)."""
    package = module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolved against the module's package
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            names += [base] + [f"{base}.{a.name}" for a in node.names]
    return names


def project_modules() -> list[Path]:
    paths = [ROOT / "offroad_types.py", ROOT / "dataset_format.py", ROOT / "config_settings.py"]
    for package in ("sim", "planner", "vehicle_link", "tools"):
        paths += sorted((ROOT / package).rglob("*.py"))
    return paths


def violations(path: Path) -> list[str]:
    """What `path` imports against the rule, as '<module> imports <name>: <why>'."""
    rel = path.relative_to(ROOT).as_posix()
    owner = rel.split("/")[0].removesuffix(".py")
    entry_point = rel.startswith("tools/") and rel.count("/") == 1 and path.stem != "__init__"
    found = []
    for name in imports(path):
        top = name.split(".")[0]
        if top not in PROJECT or top == owner and owner != "tools":
            continue
        allowed = MAY_IMPORT[owner] | ({"sim"} if rel == SIM_VEHICLE else set())
        if top not in allowed:
            found.append(
                f"{rel} imports {top}: {owner} may import {', '.join(sorted(allowed)) or 'no project package'}"
            )
        parts = name.split(".")
        if top == "tools" and len(parts) >= 2 and parts[1] in ENTRY_POINTS and f"tools/{parts[1]}.py" != rel:
            what = "an entry point" if entry_point else "tools' library"
            found.append(f"{rel} imports {name}: {what} never imports an entry point (tools/{parts[1]}.py)")
    return list(dict.fromkeys(found))  # `from a import b` names a twice


def test_the_walk_covers_every_package():
    paths = project_modules()
    for package in ("sim", "planner", "vehicle_link", "tools"):
        assert sum(p.relative_to(ROOT).parts[0] == package for p in paths) > 5, package
    assert {"drive", "collect", "train", "study"} <= set(ENTRY_POINTS)


@pytest.mark.parametrize("path", project_modules(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_imports_follow_the_dependency_direction(path):
    assert violations(path) == []


@pytest.mark.parametrize("name", ENTRY_POINTS)
def test_every_top_level_tools_module_is_an_entry_point(name):
    """Library code lives in tools' subpackages; a top-level module runs as `python -m tools.<name>`."""
    source = (ROOT / "tools" / f"{name}.py").read_text()
    assert 'if __name__ == "__main__":' in source, (
        f"tools/{name}.py is not an entry point; move it into a family"
    )
