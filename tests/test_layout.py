"""The shape of the house: agents meet only on the wire, shared imports no
agent, the bus clients (``shared/clients/``) are imported by nothing but
the command line, each oracle family keeps to its folder, the oracle names
come from one place, tests import helpers and never each other, and the
method and the planner run without Zenoh."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.helpers.processes import REPO

AGENTS = ("camera_agent", "reasoner_agent", "arm_agent")
PURE = ["reasoner_agent/method", "arm_agent/planner.py", "arm_agent/ik.py", "arm_agent/limits.py",
        "arm_agent/world.py", "arm_agent/scene.py", "arm_agent/objects"]


def modules(path: Path) -> set[str]:
    """Every absolute module a file imports, in full (``shared.clients.demo``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def imports(path: Path) -> set[str]:
    """The top-level packages a file imports."""
    return {name.split(".")[0] for name in modules(path)}


def importing(files: list[Path], prefix: str) -> dict[str, set[str]]:
    """The files (relative) that import ``prefix`` or a module inside it, and what of it."""
    hits = {str(f.relative_to(REPO)): {m for m in modules(f) if m == prefix or m.startswith(prefix + ".")}
            for f in files}
    return {f: m for f, m in hits.items() if m}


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


def test_nothing_but_the_command_line_imports_the_clients():
    contract = [f for f in py_files("shared", *AGENTS) if "clients" not in f.relative_to(REPO).parts]
    assert importing(contract, "shared.clients") == {}


@pytest.mark.parametrize("family", ["geometric", "chat", "fakes"])
def test_an_oracle_family_imports_no_other_family(family):
    others = {"geometric", "chat", "fakes"} - {family}
    files = py_files(f"reasoner_agent/oracles/{family}")
    assert files, f"reasoner_agent/oracles/{family}/ is empty"
    offenders = {}
    for other in others:
        offenders |= importing(files, f"reasoner_agent.oracles.{other}")
    assert offenders == {}


def test_the_oracle_names_come_from_one_place():
    from reasoner_agent.oracles import BACKENDS
    from shared.oracle_names import CELL_ORACLES, HTTP_ORACLES, ORACLE_NAMES

    assert tuple(BACKENDS) == ORACLE_NAMES
    assert set(HTTP_ORACLES) <= set(CELL_ORACLES) <= set(ORACLE_NAMES)


def test_tests_import_helpers_and_never_another_test_module():
    test_modules = {f"tests.{f.stem}" for f in (REPO / "tests").glob("*.py")}
    offenders = {str(f.relative_to(REPO)): modules(f) & test_modules for f in py_files("tests", "bench")
                 if modules(f) & test_modules}
    assert offenders == {}
