"""K-GUI teaching (KG): demonstrations first, then the editor opens on the learned skill (one way:
no demonstrations after it). It opens when the participant asks (OpenEditor), at the first edit
or preview, or when teaching ends; the learned skill as it opened is kept (`pre_edit`, exported
beside the final skill) and the first edit marks the skill as edited."""

from __future__ import annotations

from study.session.modes.base import TeachingMode


class KGui(TeachingMode):
    """Demonstrations, then the editor on what was learned (the paper's K-GUI condition)."""

    name, label = "kgui", "K-GUI"
    demonstrates = True
    edits = True
    opens_editor = True
    simulated_comments = ("Easy to teach at first with the arm, then I could fix what looked wrong in the GUI.",
                          "Working in the GUI lets me tweak what I showed kinesthetically.",
                          "Combining both took longer but I trust the result more.")


MODE = KGui()
