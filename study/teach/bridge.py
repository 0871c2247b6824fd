"""The plugins' one way to the session: `TeachContext` holds the session and the teaching model.

The session has the methods of `TeachSessionProtocol`: `runner_session.RunnerSession`, which
turns each call into an event of the study runner (`study.runner.Runner`) and computes
`state()` from the runner's view. Sim plugins call these methods on the sim thread only; the
viewer plugins see the session only through `messages.TeachSnapshot` (the result of `state()`).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Protocol

from mujoco.studio import messages, plugin

from study.teach.messages import TeachActionEvent
from study.teach.scene import TeachModel


class TeachSessionProtocol(Protocol):
    def state(self) -> dict[str, Any]: ...
    def tick(self) -> None: ...
    def demonstration_started(self) -> bool: ...
    def keyframe_recorded(self, position, orientation, qpos) -> bool: ...
    def demonstration_ended(self) -> bool: ...
    def demonstration_discarded(self) -> bool: ...
    def hand_toggled(self) -> str: ...
    def open_in_editor(self) -> bool: ...
    def gui_created(self, keyframe=None) -> int: ...
    def gui_selected(self, index: int) -> bool: ...
    def gui_changed(self, index: int, event: str, **changes: Any) -> bool: ...
    def gui_deleted(self, index: int) -> bool: ...
    def gui_reordered(self, index: int, to_index: int) -> bool: ...
    def gui_hand_toggled(self, index: int) -> bool: ...
    def request_preview(self) -> bool: ...
    def take_plan(self) -> dict | None: ...
    def robot_state(self, qpos, hand: str) -> None: ...
    def next(self) -> None: ...
    def pause(self) -> None: ...
    def resume(self) -> None: ...
    def note(self, text: str) -> None: ...
    def survey_answer(self, question_id: str, answer: Any) -> None: ...


@dataclasses.dataclass
class TeachContext:
    """Shared by the sim plugins of one viewer (sim thread only)."""

    session: Any
    tm: TeachModel | None = None
    #: time of the last mocap drag message from the viewer (monotonic), per mocap id
    last_drag: dict = dataclasses.field(default_factory=dict)
    #: a running preview: {"times": [...], "qpos": [[...]], "hands": [...], "t0": monotonic}
    playback: dict | None = None
    planning: bool = False
    _state: dict | None = None
    #: set by every action; the scene plugin then publishes the new state at once
    dirty: bool = True

    def state(self) -> dict:
        """The session's state, computed at most once per sim step (see `invalidate`)."""
        if self._state is None:
            self._state = self.session.state()
        return self._state

    def invalidate(self, action: bool = False) -> None:
        self._state = None
        if action:
            self.dirty = True

    def dragging(self, mocap_id: int, window: float = 0.35) -> bool:
        return time.monotonic() - self.last_drag.get(mocap_id, -1e9) < window


class ActionSim(plugin.SimPlugin):
    """The sim side of one panel: runs the panel's `ACTIONS` on the session (`act`), then marks
    the state dirty so the viewer sees the result at once. Other actions pass on to other panels."""

    ACTIONS: tuple[str, ...] = ()

    def __init__(self, ctx: TeachContext):
        self.ctx = ctx

    @messages.handler
    def on_action(self, event: TeachActionEvent) -> bool | None:
        if event.action not in self.ACTIONS:
            return None
        self.act(event, self.ctx.session)
        self.ctx.invalidate(action=True)
        return True

    def act(self, event: TeachActionEvent, session: Any) -> None:
        raise NotImplementedError
