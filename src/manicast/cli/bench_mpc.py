"""CLI commands: placeholder module, filled in by its owner (registers nothing yet)."""

from __future__ import annotations

import argparse


def register(groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add this module's commands to the group parsers (`groups["data"]`, ...)."""
