#!/usr/bin/env python3
"""Writes docs/reference.md, the field-by-field reference of every message and file format,
from the pydantic models themselves (the same models ``guide-agent schema`` and ``svp schema``
print), so the reference cannot drift from the code: ``--check`` exits 1 when the file in the
repository differs from what the models say (a test runs it).

    python3 tools/make_reference.py            # rewrite docs/reference.md
    python3 tools/make_reference.py --check    # exit 1 if it is out of date
"""

from __future__ import annotations

import argparse
import inspect
import re
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pydantic import BaseModel  # noqa: E402
from pydantic.fields import FieldInfo  # noqa: E402
from pydantic_core import PydanticUndefined  # noqa: E402

from guide_msgs import messages  # noqa: E402
from svp import models, scenario  # noqa: E402
from svp.routes.models import Route, RouteStep  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "docs" / "reference.md"

SECTIONS: list[tuple[str, str, list[type[BaseModel]]]] = [
    (
        "Zenoh messages",
        "One model per key (docs/interfaces.md has the keys); JSON, numbers finite, unknown "
        "fields ignored on input and never produced.",
        list(messages.WIRE_MODELS),
    ),
    (
        "The route of a route utterance",
        "In the scenario frame; what the spoken words say, step by step.",
        [Route, RouteStep],
    ),
    (
        "Plan request and result",
        "`svp plan` reads a PlanRequest and prints a PlanResult; the `guide/{r}/svp/plan` "
        "queryable does the same over Zenoh.",
        [
            models.PlanRequest,
            models.LandmarkRequest,
            models.VisitorModel,
            models.GuideModel,
            models.PlannerParams,
            models.PlanResult,
            models.Point2,
            models.Pose2,
        ],
    ),
]


def _scenario_models() -> list[type[BaseModel]]:
    return [
        scenario.ScenarioSpec,
        scenario.GridSpec,
        scenario.GuideSpec,
        scenario.LandmarkSpec,
        scenario.DestinationSpec,
        scenario.RouteSpec,
        scenario.VisitorPreset,
    ]


def _type(annotation: Any) -> str:
    text = getattr(annotation, "__name__", None) if isinstance(annotation, type) else None
    if text is None:
        text = str(annotation)
    text = re.sub(r"\b(typing|svp\.models|svp\.routes\.models|svp\.scenario)\.", "", text)
    text = re.sub(r"<class '([\w.]+)'>", lambda m: m.group(1).rsplit(".", 1)[-1], text)
    return text.replace("NoneType", "None").replace("|", "\\|")


def _default(field: FieldInfo) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        try:
            value = field.default_factory()  # type: ignore[call-arg]
        except TypeError:
            return "(computed)"
    else:
        value = field.default
    if value is PydanticUndefined:
        return "required"
    if isinstance(value, BaseModel):
        return "(defaults)"
    return f"`{value!r}`"


_LIMITS = {
    "gt": ">",
    "ge": ">=",
    "lt": "<",
    "le": "<=",
    "min_length": "length >=",
    "max_length": "length <=",
}


def _limits(field: FieldInfo) -> str:
    """The field's bounds, as the model checks them (``0.3 < x < 2.5``, lengths)."""
    parts = []
    for meta in field.metadata:
        for attr, symbol in _LIMITS.items():
            value = getattr(meta, attr, None)
            if value is not None:
                parts.append(f"{symbol} {value}")
    return f" ({', '.join(parts)})" if parts else ""


def _doc(model: type[BaseModel]) -> str:
    doc = inspect.getdoc(model) or ""
    if model.__doc__ is None or doc == inspect.getdoc(BaseModel):
        return ""
    first = doc.split("\n\n", 1)[0]
    return " ".join(first.split())


def _table(model: type[BaseModel]) -> list[str]:
    lines = [f"### {model.__name__}", ""]
    doc = _doc(model)
    if doc:
        lines += [doc, ""]
    lines += ["| field | type | default | what |", "| --- | --- | --- | --- |"]
    for name, field in model.model_fields.items():
        what = " ".join((field.description or "").split()).replace("|", "\\|")
        what = (what + _limits(field)).strip()
        lines.append(f"| `{name}` | {_type(field.annotation)} | {_default(field)} | {what} |")
    return [*lines, ""]


def render() -> str:
    lines = [
        "# Reference: messages, plans and scenario files",
        "",
        "Generated from the pydantic models by `python3 tools/make_reference.py`; do not edit",
        "by hand (a test fails when this file and the models disagree). What the keys, commands",
        "and promises are is in `interfaces.md`; the JSON Schemas themselves are printed by",
        "`guide-agent schema` and `svp schema`. Units: metres, seconds, radians.",
        "",
    ]
    sections = [
        *SECTIONS,
        (
            "Scenario files (`scenario.toml`)",
            "Each table of the file is one of these models; unknown keys are refused.",
            _scenario_models(),
        ),
    ]
    for title, intro, group in sections:
        lines += [f"## {title}", "", intro, ""]
        for model in group:
            lines += _table(model)
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the file is stale")
    args = parser.parse_args()
    text = render()
    if args.check:
        current = OUT.read_text() if OUT.exists() else ""
        if current != text:
            print(
                f"{OUT.name} is out of date: run python3 tools/make_reference.py", file=sys.stderr
            )
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
