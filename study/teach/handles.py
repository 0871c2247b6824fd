"""Removing viser scene and GUI handles that may already be gone (a closed tab, a stopped server)."""

from __future__ import annotations

from typing import Any


def remove_all(handles: list[Any]) -> None:
    """Remove every handle, ignoring ones viser has dropped already, and empty the list."""
    for h in handles:
        try:
            h.remove()
        except Exception:  # already removed with its client or server: nothing left to remove
            pass
    handles.clear()
