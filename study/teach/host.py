"""What the pages ask of the front end that hosts them: one Protocol per page.

`app.Frontend` builds the pages and passes itself in; the pages name these types, never
`Frontend`, so `page`, `experimenter` and `feedback_panel` do not import `app` (no import
circle), and each says in one place what it uses of the front end.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ContextManager, Protocol

if TYPE_CHECKING:  # types only: none of these imports app
    from study.runner import Runner
    from study.session.view import View
    from study.teach.boxes import Boxes
    from study.teach.world import World


class ActionHost(Protocol):
    """What any participant control uses: the runner's latest view and `act` (a refusal becomes
    the page's message)."""

    view: View

    def act(self, event: Any) -> bool: ...

    def say(self, text: str, kind: str = "info") -> None: ...


class FeedbackHost(ActionHost, Protocol):
    """What the live-feedback panel uses besides actions: the practice scene shown, and timings."""

    metrics: dict[str, list]

    def practice_scene_name(self) -> str | None: ...

    def hide_practice_scene(self) -> None: ...


class PageHost(FeedbackHost, Protocol):
    """What the participant's page uses: the 3D world and boxes, the hand gizmo's joints, the
    editor's drags, previews, the camera, surveys and the page's message."""

    runner: Runner
    world: World
    boxes: Boxes
    lock: ContextManager[Any]
    animating: bool

    def send_qpos(self, qpos, final: bool) -> bool: ...

    def record_keyframe(self) -> bool: ...

    def create_keyframe(self, client) -> bool: ...

    def gui_edit(self, kind: str, index: int, values: dict) -> bool: ...

    def preview(self, client) -> bool: ...

    def camera(self, client, which: str) -> None: ...

    def answer(self, qid: str, value) -> bool: ...

    def condition_name(self, cid: str | None) -> str: ...

    def message_for_page(self) -> tuple[str, str, bool]: ...


class ExperimenterHost(Protocol):
    """What the experimenter's page uses: the view, its own actions, the participant's URL and tab."""

    runner: Runner
    view: View
    url: str

    def act_experimenter(self, event: Any) -> tuple[bool, str]: ...

    def condition_name(self, cid: str | None) -> str: ...

    def controller_connected(self) -> bool: ...
