"""The dependency rule (docs/architecture.md): the planner package imports neither sim nor vehicle_link."""

import ast
from pathlib import Path

PLANNER = Path(__file__).resolve().parents[1] / "planner"


def test_planner_never_imports_sim_or_vehicle_link():
    paths = sorted(PLANNER.rglob("*.py"))
    assert len(paths) > 20  # the subpackages are walked too
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert name.split(".")[0] not in ("sim", "vehicle_link"), (
                    f"{path.relative_to(PLANNER)} imports {name}"
                )
