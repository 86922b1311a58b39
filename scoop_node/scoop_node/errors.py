"""The package's one exception base."""

from __future__ import annotations


class NodeError(Exception):
    """Base of every error raised by scoop_node."""


class ParameterError(NodeError, ValueError):
    """A parameter spec is malformed, or a parameter's value breaks its spec (message says how)."""
