"""Errors the CLI reports as one clear line (never a traceback)."""

from __future__ import annotations


class GraphmapError(Exception):
    """Base of every error graphmap reports to the user."""


class ConfigError(GraphmapError):
    """A configuration file or override is invalid; the message names the key."""


class InputError(GraphmapError):
    """An input file is missing, unreadable or malformed; the message names the file (and topic or line)."""
