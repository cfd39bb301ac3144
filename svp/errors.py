"""Errors the planner raises on bad input: each message is one line naming the culprit."""

from __future__ import annotations

from pydantic import ValidationError


class SvpError(Exception):
    """Base of every error the planner raises on purpose."""


class ScenarioError(SvpError):
    """A scenario folder, its TOML or its mesh is unusable (message names the culprit)."""


class RequestError(SvpError, ValueError):
    """A plan request is malformed or refers to something the scenario does not have."""


def condense(exc: ValidationError, *, where: str = "input", flag: bool = False) -> str:
    """A pydantic error as one line: the first problem, where it is, and how many more.

    ``where`` names the location of an error at the top level; ``flag`` spells the location as
    a command-line option (``time_scale`` becomes ``--time-scale``)."""
    errors = exc.errors()
    if not errors:
        return str(exc).splitlines()[0] if str(exc) else where
    first = errors[0]
    loc = ".".join(str(p) for p in first["loc"]) or where
    if flag:
        loc = "--" + loc.replace("_", "-")
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return " ".join(f"{loc}: {first['msg']}{more}".split())
