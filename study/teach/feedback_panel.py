"""The "Practice scenes" panel: live robustness feedback on the participant's page (issue 13).

Shown only in a condition whose protocol says `feedback = "robustness"` (`view()["feedback"]`),
in its practice and teaching phases. After each edit (G, K-GUI) or finished demonstration (K,
K-GUI) it says "Your skill works in N of M practice scenes", which keyframe fails most often and
why (the runner's words, `view()["feedback_result"]`), and "Checking your latest change..."
while the newest skill is being evaluated. "Look at a failing scene" draws the next failing
practice scene's obstacles around the arm and the boxes (`practice_scene.PracticeScene`, via the
runner event `FeedbackLook`, which the log records); "Hide the scene" takes it away.
The score is also kept in one notification over the 3D view (top left, updated in place), so it
stays in sight while the participant scrolls the panel to edit a box.
"""

from __future__ import annotations

import html
import time
from study.session.feedback import FeedbackLook
from study.teach.host import FeedbackHost

WAITING = "After your next change, this shows in how many practice scenes (with obstacles) your skill works."


#: what the practice scenes are, in the words the preview uses for its own scene
SCENES = "(the task's scene with obstacles added)"
#: at most this many groups of failing scenes are listed
MAX_GROUPS = 4


def _groups_html(groups: list[dict]) -> str:
    """Every failing scene's reason, grouped ("9 scenes: keyframe 2: ..."), most scenes first."""
    if not groups:
        return ""
    items = []
    for g in groups[:MAX_GROUPS]:
        c, k = int(g.get("count") or 0), g.get("keyframe")
        where = f"keyframe {k}: " if k is not None else ""
        items.append(f"<li><b>{c} scene{'s' if c != 1 else ''}</b>: {html.escape(where + _words(g.get('reason')))}</li>")
    rest = sum(int(g.get("count") or 0) for g in groups[MAX_GROUPS:])
    if rest:
        items.append(f"<li>{rest} more scene{'s' if rest != 1 else ''} for other reasons</li>")
    return ("<div style='font-size:0.9em'>Why they fail:<ul style='margin:2px 0 4px 0;padding-left:1.2em'>"
            + "".join(items) + "</ul></div>")


def _words(reason) -> str:
    """The runner's reason as the page words it (the page says "keyframe", not "c-keyframe")."""
    return str(reason or "").replace("c-keyframe", "keyframe")


class FeedbackPanel:
    """The participant page's live-feedback controls: the practice-scenes folder (score, 'Look at a
    failing scene', 'Hide the scene') and a notification with the latest score."""

    def __init__(self, gui, fe: FeedbackHost, client=None):
        self.fe = fe
        self.client = client
        self.toast = None
        self._toast_key: tuple = ()
        self.folder = gui.add_folder("Practice scenes", visible=False)
        with self.folder:
            self.text = gui.add_html("")
            self.b_look = gui.add_button("Look at a failing scene", icon="eye",
                                         hint="Shows the obstacles of a practice scene where your skill fails")
            self.b_hide = gui.add_button("Hide the scene", color="gray", icon="eye-off", visible=False)
        self.b_look.on_click(lambda ev: self.look())
        self.b_hide.on_click(lambda ev: self.fe.hide_practice_scene())
        self._content = ""
        self._next = 0

    @staticmethod
    def wanted(v: dict) -> bool:
        """The view calls for the panel: a robustness-feedback condition, practising or teaching."""
        return v.get("feedback") == "robustness" and v.get("phase") in ("practice", "teaching")

    def look(self) -> None:
        """Show the next failing practice scene (in turn); says so when no scene fails."""
        fb = self.fe.view.get("feedback_result") or {}
        failing = fb.get("failing") or []
        if not failing:
            self.fe.say("Your skill works in every practice scene: there is no failing scene to look at.")
            return
        name = failing[self._next % len(failing)]
        self._next += 1
        self.fe.act(FeedbackLook(name))

    def _update_toast(self, fb: dict | None, pending: bool) -> None:
        if self.client is None:
            return
        if fb is None:
            if self.toast is not None:
                self.toast.remove()
                self.toast, self._toast_key = None, ()
            return
        busy = bool(pending or fb.get("pending") or not fb.get("current"))
        n_ok, n = fb.get("n_ok"), fb.get("n_total")
        body = f"Your skill works in {n_ok} of {n} practice scenes."
        if fb.get("worst_keyframe") is not None:
            body += f" Keyframe {fb['worst_keyframe']} fails most often."
        if busy:
            body += " Checking your latest change..."
        color = "green" if n_ok == n else ("yellow" if n_ok else "red")
        key = (body, color, busy)
        if key == self._toast_key:
            return
        self._toast_key = key
        if self.toast is None:
            self.toast = self.client.add_notification("Practice scenes", body, loading=busy,
                                                      with_close_button=False, color=color)
        else:
            self.toast.body, self.toast.color, self.toast.loading = body, color, busy

    def remove(self) -> None:
        """Take the score notification off the page."""
        if self.toast is not None:
            try:
                self.toast.remove()
            except Exception:
                pass
            self.toast = None

    def update(self, v: dict) -> None:
        """Redraw the folder and the notification from view `v` (hidden when the panel is not wanted)."""
        show = self.wanted(v)
        if self.folder.visible != show:
            self.folder.visible = show
        fb = v.get("feedback_result") if show else None
        self._update_toast(fb, bool(v.get("feedback_pending")))
        if not show:
            return
        done = ""
        shown = self.fe.practice_scene_name()
        if fb is None:
            body = f"<p>{html.escape(WAITING)}</p>"
            if v.get("feedback_pending"):
                body = "<p><i>Checking your skill in the practice scenes...</i></p>"
        else:
            n_ok, n = fb.get("n_ok"), fb.get("n_total")
            color = "#d1e7dd" if n_ok == n else ("#fff3cd" if n_ok else "#f8d7da")
            body = (f"<div style='background:{color};padding:8px 10px;border-radius:6px;font-size:1.05em'>"
                    f"Your skill works in <b>{n_ok} of {n}</b> practice scenes {SCENES}.</div>")
            if fb.get("worst_keyframe") is not None:
                c = fb.get("worst_count")
                body += (f"<p>Keyframe <b>{fb['worst_keyframe']}</b> fails most often ({c} scene"
                         f"{'s' if c != 1 else ''}): {html.escape(_words(fb.get('reason')))}.</p>")
            elif n_ok != n:
                body += f"<p>{html.escape(_words(fb.get('reason')))}</p>"
            body += _groups_html(fb.get("failures") or [])
            if fb.get("pending") or not fb.get("current"):
                body += "<p><i>Checking your latest change...</i></p>"
            else:  # the evaluation shown, for benchmarks/feedback.py (edit -> meter in the browser)
                done = f" data-fb='{int(fb.get('request_id') or 0)}'"
        if shown:
            body += f"<p>Showing practice scene <b>{html.escape(shown)}</b>.</p>"
        body = f"<div{done} style='line-height:1.45;overflow-wrap:normal;word-break:normal'>{body}</div>"
        if body != self._content:
            self._content = body
            self.text.content = body
            if done:  # when each result went to the page (benchmarks/feedback.py)
                self.fe.metrics["feedback_shown"].append((time.time(), fb.get("request_id")))
        failing = bool(fb and fb.get("failing"))
        if self.b_look.disabled == failing:
            self.b_look.disabled = not failing
        if self.b_hide.visible != bool(shown):
            self.b_hide.visible = bool(shown)
