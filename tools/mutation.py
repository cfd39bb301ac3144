#!/usr/bin/env python3
"""Mutation testing of the modules where a bug costs a visitor most (not part of CI: a tool).

Each mutant is one small bug of the kind a person makes: a comparison turned (``<`` for
``<=``, ``==`` for ``!=``), ``+`` for ``-``, ``*`` for ``/``, ``and`` for ``or``, a ``not``
dropped, an ``if`` negated, a number nudged (``n + 1``, ``x * 1.5``), ``True`` for ``False``.
It is written into a copy of the repository (one per job), the tests that cover the module
run there (``-x``, with a timeout of three times their clean run), and the mutant is *killed*
when they fail. Survivors are listed with their line, so a test can be written for each, or
the mutant written down as equivalent in ``docs/TESTING.md``.

Log calls, docstrings, f-strings and type annotations are never mutated. A module with more
possible mutants than ``--max-per-module`` gets a seeded random sample of them (the same
seed, the same mutants).

    python3 tools/mutation.py                       # every module, 25 mutants each, 2 jobs
    python3 tools/mutation.py svp/cost.py --max-per-module 0   # all of one module's mutants
    python3 tools/mutation.py --json out.json --markdown       # a report, and rows for docs
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from queue import Queue

ROOT = Path(__file__).resolve().parent.parent

#: module -> the tests that cover it (pytest arguments, relative to the repository).
MODULES: dict[str, list[str]] = {  # quickest first: with -x a killed mutant ends early
    "svp/constraints.py": [
        "tests/svp/test_cost.py",
        "tests/svp/test_search.py",
        "tests/svp/test_acceptable_placements.py",
        "tests/svp/test_planner.py",
    ],
    "svp/cost.py": [
        "tests/svp/test_cost.py",
        "tests/svp/test_search.py",
        "tests/svp/test_planner.py",
    ],
    "svp/placement.py": [
        "tests/svp/test_placement.py",
        "tests/svp/test_acceptable_placements.py",
        "tests/svp/test_planner.py",
    ],
    "svp/measure.py": [
        "tests/svp/test_measure.py",
        "tests/svp/test_bodies.py",
        "tests/svp/test_acceptable_placements.py",
        "tests/svp/test_planner.py",
    ],
    "svp/search.py": ["tests/svp/test_search.py", "tests/svp/test_planner.py"],
    "guide_agent/task/ledger.py": ["tests/guide_agent/task/test_ledger.py"],
    "guide_agent/places.py": [
        "tests/guide_agent/test_places.py",
        "tests/guide_agent/task/test_place_words.py",
    ],
    "guide_agent/kiosk/auth.py": [
        "tests/guide_agent/kiosk/test_kiosk_auth.py",
        "tests/guide_agent/kiosk/test_kiosk_web.py",
    ],
    "guide_agent/net/delivery.py": [
        "tests/guide_agent/net/test_delivery.py",
        "-k",
        "outage_is_recovered or twice or connects_after or live_only",
    ],
    "svp/routes/words.py": ["tests/svp/test_route_words.py", "tests/scenarios/test_directions.py"],
    "svp/routes/directions.py": [
        "tests/svp/test_route_directions.py",
        "tests/svp/test_route_words.py",
        "tests/svp/test_route_anchors.py",
        "tests/scenarios/test_directions.py",
    ],
}

_COMPARE_SWAP: dict[type, type] = {
    ast.Lt: ast.LtE,
    ast.LtE: ast.Lt,
    ast.Gt: ast.GtE,
    ast.GtE: ast.Gt,
    ast.Eq: ast.NotEq,
    ast.NotEq: ast.Eq,
    ast.In: ast.NotIn,
    ast.NotIn: ast.In,
    ast.Is: ast.IsNot,
    ast.IsNot: ast.Is,
}
_BINOP_SWAP: dict[type, type] = {
    ast.Add: ast.Sub,
    ast.Sub: ast.Add,
    ast.Mult: ast.Div,
    ast.Div: ast.Mult,
    ast.FloorDiv: ast.Div,
}
_SYMBOL = {
    ast.Lt: "<",
    ast.LtE: "<=",
    ast.Gt: ">",
    ast.GtE: ">=",
    ast.Eq: "==",
    ast.NotEq: "!=",
    ast.In: "in",
    ast.NotIn: "not in",
    ast.Is: "is",
    ast.IsNot: "is not",
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.FloorDiv: "//",
    ast.And: "and",
    ast.Or: "or",
}
_LOG_NAMES = {"log", "logger", "logging", "warnings"}


@dataclass(frozen=True)
class Mutant:
    module: str
    index: int  # the index-th mutation point of the module, in AST walk order
    line: int
    what: str


@dataclass
class Outcome:
    mutant: Mutant
    status: str  # killed | survived | timeout
    seconds: float


def _skipped_nodes(tree: ast.Module) -> set[int]:
    """ids of nodes never mutated: log calls, docstrings, f-strings, annotations."""
    skip: set[int] = set()

    def mark(node: ast.AST) -> None:
        for sub in ast.walk(node):
            skip.add(id(sub))

    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            base = f.value if isinstance(f, ast.Attribute) else None
            if isinstance(base, ast.Name) and base.id in _LOG_NAMES:
                mark(node)
        elif isinstance(node, ast.JoinedStr):
            mark(node)
        elif isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        elif isinstance(node, ast.arg) and node.annotation is not None:
            mark(node.annotation)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.returns:
            mark(node.returns)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                mark(body[0])
    return skip


def _points(tree: ast.Module) -> Iterator[tuple[ast.AST, int, str]]:
    """(node, which operand, description) of every mutation point, in a fixed order."""
    skip = _skipped_nodes(tree)
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                new = _COMPARE_SWAP.get(type(op))
                if new is not None:
                    yield node, i, f"{_SYMBOL[type(op)]} -> {_SYMBOL[new]}"
        elif isinstance(node, ast.BinOp) and type(node.op) in _BINOP_SWAP:
            yield node, 0, f"{_SYMBOL[type(node.op)]} -> {_SYMBOL[_BINOP_SWAP[type(node.op)]]}"
        elif isinstance(node, ast.AugAssign) and type(node.op) in _BINOP_SWAP:
            old, new = _SYMBOL[type(node.op)], _SYMBOL[_BINOP_SWAP[type(node.op)]]
            yield node, 0, f"{old}= -> {new}="
        elif isinstance(node, ast.BoolOp):
            yield node, 0, "and -> or" if isinstance(node.op, ast.And) else "or -> and"
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            yield node, 0, "not dropped"
        elif isinstance(node, ast.If):
            yield node, 0, "if negated"
        elif isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool):
                yield node, 0, f"{v} -> {not v}"
            elif isinstance(v, int):
                yield node, 0, f"{v} -> {v + 1}"
            elif isinstance(v, float):
                yield node, 0, f"{v!r} -> {v * 1.5 if v else 1.0!r}"


def _mutate(node: ast.AST, operand: int) -> None:
    if isinstance(node, ast.Compare):
        node.ops[operand] = _COMPARE_SWAP[type(node.ops[operand])]()
    elif isinstance(node, ast.BinOp | ast.AugAssign):
        node.op = _BINOP_SWAP[type(node.op)]()
    elif isinstance(node, ast.BoolOp):
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
    elif isinstance(node, ast.If):
        node.test = ast.UnaryOp(op=ast.Not(), operand=node.test)
    elif isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool):
            node.value = not v
        elif isinstance(v, int):
            node.value = v + 1
        else:
            node.value = v * 1.5 if v else 1.0


class _DropNot(ast.NodeTransformer):
    def __init__(self, target: ast.AST) -> None:
        self.target = target

    def visit_UnaryOp(self, node: ast.UnaryOp) -> ast.AST:  # noqa: N802 - ast's naming
        self.generic_visit(node)
        return node.operand if node is self.target else node


def mutants_of(module: str) -> list[Mutant]:
    tree = ast.parse((ROOT / module).read_text())
    return [
        Mutant(module, i, getattr(node, "lineno", 0), what)
        for i, (node, _, what) in enumerate(_points(tree))
    ]


def mutated_source(mutant: Mutant) -> str:
    tree = ast.parse((ROOT / mutant.module).read_text())
    node, operand, _ = list(_points(tree))[mutant.index]
    if isinstance(node, ast.UnaryOp):
        tree = _DropNot(node).visit(tree)
    else:
        _mutate(node, operand)
    return ast.unparse(ast.fix_missing_locations(tree))


def _copy_repo(into: Path) -> None:
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for name in files:
        src = ROOT / name
        if src.is_file():
            dst = into / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)


def _run_tests(copy: Path, module: str, timeout_s: float) -> tuple[str, float]:
    argv = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider"]
    argv += ["-o", "addopts=", *MODULES[module]]
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    t0 = time.monotonic()
    try:
        proc = subprocess.run(argv, cwd=copy, env=env, capture_output=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return "timeout", time.monotonic() - t0
    seconds = time.monotonic() - t0
    # any failure kills it: a failed assertion, or a mutant that breaks an import
    return ("survived" if proc.returncode == 0 else "killed"), seconds


def run(
    modules: list[str],
    *,
    max_per_module: int,
    seed: int,
    jobs: int,
    lines: set[int] | None = None,
) -> list[Outcome]:
    chosen: list[Mutant] = []
    for module in modules:
        every = mutants_of(module)
        if lines is not None:
            every = [m for m in every if m.line in lines]
        if max_per_module and len(every) > max_per_module:
            every = sorted(
                random.Random(f"{seed}:{module}").sample(every, max_per_module),
                key=lambda m: m.index,
            )
        chosen += every
    workdir = Path(tempfile.mkdtemp(prefix="svp-mutation-"))
    copies: Queue[Path] = Queue()
    for j in range(jobs):
        copy = workdir / f"copy{j}"
        _copy_repo(copy)
        copies.put(copy)
    baseline: dict[str, float] = {}
    first = copies.get()
    for module in modules:
        status, seconds = _run_tests(first, module, timeout_s=900)
        if status != "survived":
            raise SystemExit(f"{module}: its tests fail without a mutant; fix them first")
        baseline[module] = seconds
        print(f"baseline {module}: {seconds:.1f} s", file=sys.stderr, flush=True)
    copies.put(first)
    done = 0

    def one(mutant: Mutant) -> Outcome:
        nonlocal done
        copy = copies.get()
        target = copy / mutant.module
        original = target.read_text()
        try:
            target.write_text(mutated_source(mutant))
            status, seconds = _run_tests(
                copy, mutant.module, max(30.0, 3 * baseline[mutant.module])
            )
        finally:
            target.write_text(original)
            copies.put(copy)
        done += 1
        mark = {"killed": ".", "timeout": "t", "survived": "S"}[status]
        print(
            f"[{done}/{len(chosen)}] {mark} {mutant.module}:{mutant.line} {mutant.what}",
            file=sys.stderr,
            flush=True,
        )
        return Outcome(mutant, status, seconds)

    try:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            outcomes = list(pool.map(one, chosen))
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return outcomes


def summary(outcomes: list[Outcome]) -> dict[str, dict[str, object]]:
    rows: dict[str, dict[str, object]] = {}
    for o in outcomes:
        row = rows.setdefault(
            o.mutant.module, {"mutants": 0, "killed": 0, "timeout": 0, "survivors": []}
        )
        row["mutants"] = int(row["mutants"]) + 1  # type: ignore[call-overload]
        if o.status == "survived":
            row["survivors"].append(f"{o.mutant.line}: {o.mutant.what}")  # type: ignore[attr-defined]
        else:
            row[o.status] = int(row[o.status]) + 1  # type: ignore[call-overload]
    for row in rows.values():
        dead = int(row["killed"]) + int(row["timeout"])  # type: ignore[call-overload]
        row["score"] = dead / int(row["mutants"])  # type: ignore[call-overload]
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("modules", nargs="*", help=f"default: {', '.join(MODULES)}")
    parser.add_argument("--max-per-module", type=int, default=25, help="0: every mutant")
    parser.add_argument("--seed", type=int, default=22)
    parser.add_argument("--jobs", type=int, default=2, help="mutants tested at once")
    parser.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    parser.add_argument(
        "--lines", type=int, nargs="+", help="only the mutants on these lines (all of them)"
    )
    parser.add_argument("--json", type=Path, help="write every outcome here")
    parser.add_argument("--markdown", action="store_true", help="print docs/TESTING.md rows")
    args = parser.parse_args()
    modules = args.modules or list(MODULES)
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        parser.error(f"no tests are mapped for {', '.join(unknown)} (see MODULES)")
    if args.list:
        for m in modules:
            for mutant in mutants_of(m):
                print(f"{m}:{mutant.line} #{mutant.index} {mutant.what}")
        return 0
    outcomes = run(
        modules,
        max_per_module=0 if args.lines else args.max_per_module,
        seed=args.seed,
        jobs=args.jobs,
        lines=set(args.lines) if args.lines else None,
    )
    rows = summary(outcomes)
    if args.json:
        args.json.write_text(
            json.dumps({"outcomes": [asdict(o) for o in outcomes], "summary": rows}, indent=2)
        )
    print(f"{'module':<28}{'mutants':>8}{'killed':>8}{'score':>8}")
    for module, row in rows.items():
        dead = int(row["killed"]) + int(row["timeout"])  # type: ignore[call-overload]
        print(f"{module:<28}{row['mutants']:>8}{dead:>8}{row['score']:>8.0%}")
        for s in row["survivors"]:  # type: ignore[attr-defined]
            print(f"    survived {module}:{s}")
    if args.markdown:
        print("\n| module | mutants | killed | score |\n| --- | --- | --- | --- |")
        for module, row in rows.items():
            dead = int(row["killed"]) + int(row["timeout"])  # type: ignore[call-overload]
            print(f"| `{module}` | {row['mutants']} | {dead} | {row['score']:.0%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
