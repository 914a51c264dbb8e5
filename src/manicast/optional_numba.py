"""numba where it is installed, else ``None``: every compiled kernel of manicast is optional.

Each kernel module takes ``numba`` from here and says whether it can run (its ``AVAILABLE``); its
callers fall back to the torch reference without it.
"""

from __future__ import annotations

from typing import Any

numba: Any
try:
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

__all__ = ["numba"]
