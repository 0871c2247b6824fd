"""The editor's list of the selected c-keyframe's hand orientations (issue 27).

A c-keyframe may allow the hand several orientations: the robot may reach the box holding its
hand in any one of them. The list shows them (one button each: a click selects it, and the
rings and the typed roll/pitch/yaw then turn that one); "Add orientation" copies the selected
one for the rings to turn; "Remove orientation" removes the selected one (one always stays).
Every action goes to the runner (`GuiAddOrientation`, `GuiRemoveOrientation`,
`GuiSelectOrientation`), which logs and undoes them like every other edit.
"""

from __future__ import annotations

from study import runner as R
from study.teach import geometry
from study.teach.host import ActionHost

#: as ckf.skill.MAX_ORIENTATIONS (the runner refuses more anyway)
MAX_ORIENTATIONS = 8


def orientations_of(k: dict) -> list:
    """A c-keyframe dict's orientations (its "orientations", else its one "orientation")."""
    return list(k.get("orientations") or [k["orientation"]])


class OrientationList:
    """The editor's folder listing the selected c-keyframe's hand orientations, with Add and Remove
    (module docstring); each action is a runner event."""

    def __init__(self, gui, fe: ActionHost):
        self.gui, self.fe = gui, fe
        # closed at first, like the typed values: with 8 keyframes, the typed values open and a
        # preview's sentence, Preview and the camera buttons must still fit 1366x768 (issue 22)
        self.folder = gui.add_folder("Hand orientations", expand_by_default=False)
        with self.folder:
            self.md = gui.add_markdown("")
            self.rows_folder = gui.add_folder(None)
            self.b_add = gui.add_button("Add orientation", icon="plus",
                                        hint="Another way the hand may be turned here: a copy of the selected one, "
                                             "for the rings to turn")
            self.b_remove = gui.add_button("Remove orientation", color="red", icon="minus",
                                           hint="Remove the selected orientation (one always stays)")
        self.b_add.on_click(lambda ev: self.fe.act(R.GuiAddOrientation()))
        self.b_remove.on_click(lambda ev: self.fe.act(R.GuiRemoveOrientation()))
        self.rows: list = []
        self._key = ""

    def update(self, k: dict | None, selected: int, paused: bool) -> None:
        """Show keyframe dict k's orientations, `selected` highlighted (None k: hidden)."""
        self.folder.visible = k is not None
        if k is None:
            return
        os_ = orientations_of(k)
        key = repr((os_, selected))
        if key != self._key:
            self._key = key
            for r in self.rows:
                r.remove()
            self.rows = []
            if len(os_) > 1:
                with self.rows_folder:
                    for m, q in enumerate(os_):
                        rpy = " / ".join(f"{round(float(x)):d}" for x in geometry.rpy_deg(q))
                        b = self.gui.add_button(f"{'▶ ' if m == selected else ''}Orientation {m + 1} · {rpy} deg",
                                                color="orange" if m == selected else "gray")
                        b.on_click(lambda ev, m=m: self.fe.act(R.GuiSelectOrientation(m)))
                        self.rows.append(b)
            # one orientation: no paragraph (Add orientation's hint says what it does); the panel must
            # keep Preview and the camera buttons on an 800-px screen with 8 keyframes (issue 22)
            self.md.content = ("The hand may reach this keyframe turned in any of these ways; the rings and "
                               "the typed roll/pitch/yaw turn the selected one." if len(os_) > 1 else "")
            self.md.visible = len(os_) > 1
        self.b_add.disabled = paused or len(os_) >= MAX_ORIENTATIONS
        self.b_remove.disabled = paused or len(os_) < 2

    def remove(self) -> None:
        """Remove the orientation buttons (the folder and its Add / Remove buttons stay)."""
        for r in self.rows:
            r.remove()
        self.rows = []
        self._key = ""
