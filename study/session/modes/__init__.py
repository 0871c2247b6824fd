"""The teaching modes, one module each (kinesthetic, gui, kgui), registered by name.

`get(name)` is the mode a protocol's condition names (`Condition.mode`); the runner, the view,
simulated teachers and fixtures ask it what the mode takes and offers instead of comparing
names. A new mode is a module here with a `TeachingMode` subclass and one line in `_MODES` (the
protocol's check takes its names from REGISTRY), and its controls on the participant's page
(study/teach/page.py).
"""

from __future__ import annotations

from study.session.modes import gui, kgui, kinesthetic
from study.session.modes.base import NO_CAPABILITIES, Finishing, TeachingMode, TeachingState

_MODES: tuple[TeachingMode, ...] = (kinesthetic.MODE, gui.MODE, kgui.MODE)
#: name -> mode (study.protocol.MODES is its names, in this order)
REGISTRY: dict[str, TeachingMode] = {m.name: m for m in _MODES}


def get(name: str) -> TeachingMode:
    """The registered mode called `name`; KeyError naming the known ones (the protocol check
    refuses unknown modes before a runner ever asks)."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown teaching mode {name!r}; known: {', '.join(REGISTRY)}") from None


def capabilities(name: str | None, teaching: TeachingState | None) -> dict[str, bool]:
    """The view's capability keys for mode `name` (None: a step without a condition)."""
    return get(name).capabilities(teaching) if name else dict(NO_CAPABILITIES)


__all__ = ["REGISTRY", "TeachingMode", "TeachingState", "Finishing", "NO_CAPABILITIES", "get", "capabilities"]
