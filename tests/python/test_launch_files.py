"""The launch files (launch/*.launch.py, installed under share/map_scorer/launch/).

There are no launch or launch_ros wheels on PyPI, so they cannot be run here: each is
byte-compiled, and its syntax tree checked for what a launch would only find at run time
(an undeclared launch argument, a node that is not map_scorer's, the lifecycle variant
without `managed: True`).
"""

from __future__ import annotations

import ast
import py_compile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LAUNCH = sorted((REPO / "launch").glob("*.launch.py"))


def calls(tree: ast.AST, name: str) -> list[ast.Call]:
    """Calls of NAME(...) or x.NAME(...)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            if (isinstance(f, ast.Name) and f.id == name) or (isinstance(f, ast.Attribute) and f.attr == name):
                out.append(node)
    return out


def first_str(call: ast.Call) -> str | None:
    if call.args and isinstance(call.args[0], ast.Constant) and isinstance(call.args[0].value, str):
        return call.args[0].value
    return None


def keyword(call: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def test_there_are_the_three_launch_files():
    assert {p.name for p in LAUNCH} == {
        "map_scorer.launch.py", "localiser_with_map_scorer.launch.py", "map_scorer_lifecycle.launch.py"}


@pytest.mark.parametrize("path", LAUNCH, ids=lambda p: p.name)
def test_launch_file(path: Path, tmp_path):
    py_compile.compile(str(path), cfile=str(tmp_path / "out.pyc"), doraise=True)
    tree = ast.parse(path.read_text(), str(path))
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)

    declared = [first_str(c) for c in calls(tree, "DeclareLaunchArgument")]
    assert None not in declared and len(declared) == len(set(declared)), declared
    used = {first_str(c) for c in calls(tree, "LaunchConfiguration")}
    assert None not in used and used <= set(declared), f"undeclared: {used - set(declared)}"

    # map_scorer's parameter file (or its own launch file) comes from its installed share directory.
    assert any(first_str(c) == "map_scorer" for c in calls(tree, "get_package_share_directory"))
    nodes = [c for kind in ("Node", "LifecycleNode") for c in calls(tree, kind)]
    ours = [c for c in nodes if isinstance(keyword(c, "package"), ast.Constant) and keyword(c, "package").value == "map_scorer"]
    includes = [c for c in calls(tree, "join") if any(
        isinstance(a, ast.Constant) and a.value == "map_scorer.launch.py" for a in c.args)]
    assert ours or (includes and calls(tree, "IncludeLaunchDescription")), \
        "neither Node(package='map_scorer', ...) nor an include of map_scorer.launch.py"
    for c in ours:
        exe = keyword(c, "executable")
        assert isinstance(exe, ast.Constant) and exe.value == "map_scorer"
        assert keyword(c, "parameters") is not None and keyword(c, "remappings") is not None


def test_the_lifecycle_variant_starts_the_node_managed():
    tree = ast.parse((REPO / "launch/map_scorer_lifecycle.launch.py").read_text())
    (node,) = calls(tree, "LifecycleNode")
    params = keyword(node, "parameters")
    dicts = [d for d in ast.walk(params) if isinstance(d, ast.Dict)]
    managed = [v for d in dicts for k, v in zip(d.keys, d.values)
               if isinstance(k, ast.Constant) and k.value == "managed"]
    assert len(managed) == 1 and isinstance(managed[0], ast.Constant) and managed[0].value is True
    # Driven by ChangeState events (configure, then activate on reaching inactive) or by nav2's manager.
    transitions = {ast.unparse(keyword(c, "transition_id")) for c in calls(tree, "ChangeState")}
    assert transitions == {"lifecycle_msgs.msg.Transition.TRANSITION_CONFIGURE",
                           "lifecycle_msgs.msg.Transition.TRANSITION_ACTIVATE"}
    managers = [c for c in calls(tree, "Node") if ast.unparse(keyword(c, "package")) == "'nav2_lifecycle_manager'"]
    assert len(managers) == 1
