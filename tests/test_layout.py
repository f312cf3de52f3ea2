"""The shape of the house: agents meet only on the wire, shared imports no
agent, and the method and the planner run without Zenoh."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.conftest import REPO

AGENTS = ("camera_agent", "reasoner_agent", "arm_agent")
PURE = ["reasoner_agent/method", "arm_agent/planner.py", "arm_agent/ik.py", "arm_agent/limits.py",
        "arm_agent/world.py", "arm_agent/scene.py", "arm_agent/objects"]


def imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def py_files(*roots: str) -> list[Path]:
    out = []
    for root in roots:
        p = REPO / root
        out += [p] if p.is_file() else sorted(p.rglob("*.py"))
    return out


@pytest.mark.parametrize("agent", AGENTS)
def test_agents_never_import_each_other(agent):
    others = set(AGENTS) - {agent}
    offenders = {str(f.relative_to(REPO)): imports(f) & others for f in py_files(agent) if imports(f) & others}
    assert not offenders


def test_shared_imports_no_agent():
    offenders = {str(f.relative_to(REPO)): imports(f) & set(AGENTS) for f in py_files("shared") if imports(f) & set(AGENTS)}
    assert not offenders


def test_method_and_planner_import_no_zenoh():
    assert [str(f.relative_to(REPO)) for f in py_files(*PURE) if "zenoh" in imports(f)] == []
