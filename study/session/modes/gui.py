"""GUI teaching (G): the participant builds the skill's c-keyframes in the editor, open on an
empty skill from the start. No demonstrations."""

from __future__ import annotations

from study.session.modes.base import TeachingMode


class Gui(TeachingMode):
    """The c-keyframe editor only (the paper's G condition)."""

    name, label = "gui", "GUI"
    edits = True
    editor_at_start = True
    simulated_comments = ("The GUI gives more freedom but it is not that intuitive.",
                          "Hard to move the camera and the boxes in 3D.",
                          "The GUI can be accurate but it is harder to teach with.")


MODE = Gui()
