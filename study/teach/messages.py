"""Studio messages between the viewer plugins (panels) and the sim plugins (session side)."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from mujoco.studio import messages


@dataclasses.dataclass(frozen=True)
class TeachActionEvent(messages.Event):
    """A participant's or experimenter's action, from a panel to the sim thread.

    `action` names it (e.g. "record_keyframe", "gui_create", "preview"); `index` is a
    c-keyframe index where one applies; `values` carries numbers or text (JSON-able).
    """

    action: str
    index: int = -1
    values: tuple = ()
    text: str = ""


@dataclasses.dataclass(frozen=True)
class TeachSnapshot(messages.Snapshot):
    """The session's state as the panels need it, as JSON (latest wins)."""

    state_json: str

    @property
    def state(self) -> dict[str, Any]:
        return json.loads(self.state_json)

    @classmethod
    def of(cls, state: dict[str, Any]) -> "TeachSnapshot":
        return cls(json.dumps(state, sort_keys=True))
