"""The house's layers, read from the source: every import, also inside functions and under
TYPE_CHECKING, runs one way, and no two modules import each other in any form.

svp (the planner) < guide_msgs (messages, keys) < behaviours (the tree's leaves, through a
port) < guide_agent (Zenoh, the tree, the processes). The oracle is the import statements
themselves (``ast``), not the code's behaviour."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("svp", "guide_msgs", "behaviours", "guide_agent")
#: package -> what it may import among the project's packages
ALLOWED = {
    "svp": {"svp"},
    "guide_msgs": {"guide_msgs", "svp"},
    "behaviours": {"behaviours", "guide_msgs", "svp"},
    "guide_agent": {"guide_agent", "behaviours", "guide_msgs", "svp"},
}
#: third-party middleware the lower layers must not see
MIDDLEWARE = {"zenoh", "zenoh_ext"}
MAX_LINES = 700


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(path: Path, module: str) -> set[str]:
    """Every module named by an import anywhere in the file (absolute names)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


def _graph() -> nx.DiGraph:
    modules = _modules()
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for name, path in modules.items():
        for target in _imports(path, name):
            if target in modules and target != name:
                graph.add_edge(name, target)
    return graph


def test_packages_import_only_the_layers_below() -> None:
    wrong = []
    for name, path in _modules().items():
        layer = name.split(".")[0]
        for target in _imports(path, name):
            top = target.split(".")[0]
            if top in ALLOWED and top not in ALLOWED[layer]:
                wrong.append(f"{name} imports {target}")
            if top in MIDDLEWARE and layer != "guide_agent":
                wrong.append(f"{name} imports {target} (only guide_agent talks to Zenoh)")
    assert wrong == []


#: guide_agent's parts, lowest first: a module imports its own part or a lower one, never one
#: above (the plumbing knows nothing of the task, the task nothing of the processes round it)
GUIDE_AGENT_PARTS = [
    {"net", "signals", "places"},
    {"timeline", "recording"},
    {"task"},
    {"dialogue", "sim"},
    {"kiosk", "ros2"},
    {"demo"},
    {"cli", "__main__"},
]


def _part_rank(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "guide_agent" or len(parts) < 2:
        return None
    return next((i for i, group in enumerate(GUIDE_AGENT_PARTS) if parts[1] in group), None)


def test_every_part_of_guide_agent_has_a_place_in_its_order() -> None:
    unplaced = sorted(
        m
        for m in _modules()
        if m.count(".") >= 1 and m.startswith("guide_agent.") and _part_rank(m) is None
    )
    assert unplaced == []


def test_no_upward_arrow_inside_guide_agent() -> None:
    """No module imports a part above its own (recording's replay once imported the demo)."""
    up = []
    for name, path in _modules().items():
        rank = _part_rank(name)
        for target in _imports(path, name):
            other = _part_rank(target)
            if rank is not None and other is not None and other > rank:
                up.append(f"{name} imports {target}")
    assert up == []


def test_the_order_sees_an_upward_arrow_when_there_is_one(tmp_path: Path) -> None:
    """The oracle itself: the plumbing importing the agent is upward; the reverse is not."""
    bus = tmp_path / "bus.py"
    bus.write_text("from guide_agent.task.agent import GuideAgent\n", encoding="utf-8")
    targets = _imports(bus, "guide_agent.net.bus")
    assert any((_part_rank(t) or 0) > (_part_rank("guide_agent.net.bus") or 0) for t in targets)
    assert (_part_rank("guide_agent.task.agent") or 0) > (_part_rank("guide_agent.net.bus") or 0)


def test_no_two_modules_import_each_other_in_any_form() -> None:
    cycles = [c for c in nx.simple_cycles(_graph()) if len(c) > 1]
    assert cycles == [], f"import cycles: {cycles[:5]}"


@pytest.mark.parametrize("package", ["svp", "behaviours", "guide_agent"])
def test_no_file_is_over_700_lines(package: str) -> None:
    long = {
        str(p.relative_to(ROOT)): n
        for p in (ROOT / package).rglob("*.py")
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}


def test_the_reader_sees_a_cycle_when_there_is_one(tmp_path: Path) -> None:
    """The oracle itself: two files that import each other (one inside a function, one under
    TYPE_CHECKING) are found."""
    a = tmp_path / "a.py"
    a.write_text("def f():\n    from svp.b import x\n", encoding="utf-8")
    b = tmp_path / "b.py"
    b.write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from svp import a\n",
        encoding="utf-8",
    )
    assert "svp.b" in _imports(a, "svp.a")
    assert "svp.a" in _imports(b, "svp.b")


def test_the_messages_import_with_pydantic_alone() -> None:
    """A dialogue screen or a kiosk peer decodes the messages without the planner's heavy
    dependencies: with trimesh, numpy, scipy, embreex and zenoh made unimportable, the message
    models and keys still import, and a plan result still parses."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "for m in ('trimesh', 'numpy', 'scipy', 'embreex', 'zenoh', 'networkx'):\n"
        "    sys.modules[m] = None\n"
        "from guide_msgs.keys import Keys\n"
        "from guide_msgs.messages import TaskPlan, TaskResult, Utterance\n"
        'r = TaskResult.model_validate_json(b\'{"request_id": "r1", "outcome": "failed"}\')\n'
        "assert r.outcome == 'failed' and Keys('g').task_result == 'guide/g/task/result'\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_no_file_points_outside_the_repository() -> None:
    """A clone is all a reader has: no path into the workspace around it, no document that
    only lives there."""
    import subprocess

    outside = ["../" + "shared", "shared/" + "design", "shared/" + "paper", "INTERFACES" + ".md"]
    outside += ["FACTS" + ".md"]
    files = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    found = []
    for name in files:
        path = ROOT / name
        if path.suffix not in {".py", ".md", ".toml", ".txt", ".sh", ".json", ".html", ".js"}:
            continue
        if not path.is_file():
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            found += [f"{name}:{n}: {word}" for word in outside if word in line]
    assert found == []


def test_the_generated_reference_matches_the_models() -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "make_reference.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr


def test_the_readme_is_a_front_door() -> None:
    """At most 200 lines: what it is, the two commands, the command table, the layout, and
    links into docs/, each of which exists."""
    import re

    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    linked = set(re.findall(r"\]\((docs/[^)#]+)\)", text))
    assert linked, "the README links into docs/"
    assert [p for p in sorted(linked) if not (ROOT / p).exists()] == []


def test_the_command_imports_only_the_subcommand_it_runs() -> None:
    """``guide-agent --help`` loads no planner, and the sim's options load no kiosk."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from guide_agent.cli import build_parser\n"
        "build_parser(None)\n"
        "assert not any(m.startswith(('svp.', 'guide_agent.kiosk')) for m in sys.modules), "
        "sorted(m for m in sys.modules if m.startswith(('svp.', 'guide_agent.')))\n"
        "build_parser('sim')\n"
        "assert 'guide_agent.sim.command' in sys.modules\n"
        "assert not any(m.startswith('guide_agent.kiosk') for m in sys.modules)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_every_module_says_why_it_exists_in_three_lines_or_fewer() -> None:
    """A module's docstring says why it exists; the detail lives with the code it describes."""
    long = {}
    for name, path in _modules().items():
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")), clean=False)
        if doc is None:
            long[name] = 0
        elif len(doc.strip().splitlines()) > 3:
            long[name] = len(doc.strip().splitlines())
    assert long == {}
