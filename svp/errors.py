"""Errors the planner raises on bad input: each message is one line naming the culprit."""

from __future__ import annotations


class SvpError(Exception):
    """Base of every error the planner raises on purpose."""


class ScenarioError(SvpError):
    """A scenario folder, its TOML or its mesh is unusable (message names the culprit)."""


class RequestError(SvpError, ValueError):
    """A plan request is malformed or refers to something the scenario does not have."""
