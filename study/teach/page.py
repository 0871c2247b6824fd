"""The participant's page: what the one tab in control sees and can do.

It has no control that ends, skips, pauses or quits anything (those are the experimenter's:
`experimenter.py`). What it shows follows the runner's view: the phase and the time left, the
protocol's instructions plus a fixed line that names this page's own controls (so the page
does not depend on the protocol's wording), and the controls of the current mode:

- kinesthetic (K, and K-GUI before the editor): the hand gizmo (`kinesthetic.HandGuide`) and the
  buttons New demonstration, Record keyframe, Open/Close hand, End demonstration, Discard
  (K-GUI also: Edit the keyframes);
- GUI (G, and K-GUI's editor): the list of keyframes (a row selects, as does one click on a box),
  the selected box's gizmo and face handles (`editor.BoxEditor`), typed values (x/y/z and size in
  cm, the hand's roll/pitch/yaw in degrees about the world axes) with Apply, Create, Delete,
  Move up/down, Open/Close hand, Undo;
- Preview (G and K-GUI's editor), the camera buttons (reset view, top view);
- surveys as forms (`surveys.SurveyForm`) and, at the end, a thank-you screen.

Every action goes to the runner through `Frontend.act`, which shows a refusal as a message.
"""

from __future__ import annotations

import html
from typing import TYPE_CHECKING

import numpy as np

from study import runner as R
from study.teach import geometry
from study.teach.editor import BoxEditor
from study.teach.feedback_panel import FeedbackPanel
from study.teach.kinesthetic import HandGuide
from study.teach.surveys import SurveyForm

if TYPE_CHECKING:  # pragma: no cover
    from study.teach.app import Frontend

HOW_TO = {
    "kinesthetic": ("**How to move the arm:** drag the coloured arrows on the robot's hand to move it, and the "
                    "rings to turn it. Press **New demonstration**, then **Record keyframe** at each important "
                    "pose, and **End demonstration** when you are done. **Open hand / Close hand** opens or closes "
                    "the fingers."),
    "gui": ("**How to edit:** click a box (or its row below) to select it. Drag its coloured squares to move it "
            "and its rings to turn it; drag the arrows on its faces to make it bigger or smaller. "
            "**Create keyframe** adds a box, **Preview** shows the robot trying the skill."),
}
PHASE_TITLES = {"introduction": "Welcome", "practice": "Practice", "teaching": "Teaching",
                "survey": "Questions", "final_survey": "Last questions", "done": "Thank you"}


def fmt_time(s: float | None) -> str:
    s = max(0, int(round(float(s or 0))))
    return f"{s // 60}:{s % 60:02d}"


class ParticipantPage:
    def __init__(self, client, fe: "Frontend"):
        self.client = client
        self.fe = fe
        gui = client.gui
        self.gui = gui
        self._key: tuple = ()
        self._list_key = ""
        self._fields_key = ""
        self._status = ""
        self.survey: SurveyForm | None = None
        self._shown: tuple | None = None

        self.banner = gui.add_html("")
        self.instructions = gui.add_markdown("")
        self.howto = gui.add_markdown("")
        self.msg = gui.add_html("")
        self.feedback = FeedbackPanel(gui, fe, client)  # live robustness feedback (only where the protocol asks)
        # kinesthetic
        self.k_folder = gui.add_folder("Teach by moving the arm")
        with self.k_folder:
            self.k_status = gui.add_markdown("")
            self.b_new = gui.add_button("New demonstration", icon="player-play")
            self.b_record = gui.add_button("Record keyframe", color="green", icon="circle-plus")
            self.b_hand = gui.add_button("Close hand", icon="hand-grab")
            self.b_end = gui.add_button("End demonstration", icon="player-stop")
            self.b_discard = gui.add_button("Discard demonstration", color="gray", icon="trash")
            self.b_edit = gui.add_button("Edit the keyframes", color="indigo", icon="edit")
        self.b_new.on_click(lambda ev: self.fe.act(R.DemonstrationStarted()))
        self.b_record.on_click(lambda ev: self.fe.record_keyframe())
        self.b_hand.on_click(lambda ev: self.fe.act(R.HandToggled()))
        self.b_end.on_click(lambda ev: self.fe.act(R.DemonstrationEnded()))
        self.b_discard.on_click(lambda ev: self.fe.act(R.DemonstrationDiscarded()))
        self.b_edit.on_click(lambda ev: self.fe.act(R.OpenEditor()))
        # GUI editor
        self.g_folder = gui.add_folder("Keyframes")
        with self.g_folder:
            self.list_md = gui.add_markdown("")
            self.list_folder = gui.add_folder(None)
            self.rows: list = []
            self.b_create = gui.add_button("Create keyframe", color="green", icon="square-plus")
            self.b_delete = gui.add_button("Delete keyframe", color="red", icon="trash")
            self.b_up = gui.add_button("Move up (earlier)", icon="arrow-up")
            self.b_down = gui.add_button("Move down (later)", icon="arrow-down")
            self.b_khand = gui.add_button("Close hand here", icon="hand-grab")
            self.b_undo = gui.add_button("Undo last change", icon="arrow-back-up")
        self.b_create.on_click(lambda ev: self.fe.create_keyframe(self.client))
        self.b_delete.on_click(lambda ev: self.fe.act(R.GuiDelete()))
        self.b_up.on_click(lambda ev: self._reorder(-1))
        self.b_down.on_click(lambda ev: self._reorder(+1))
        self.b_khand.on_click(lambda ev: self.fe.act(R.HandToggled()))
        self.b_undo.on_click(lambda ev: self.fe.act(R.GuiUndo()))
        self.f_folder = gui.add_folder("Type exact values (cm, degrees)", expand_by_default=False)
        with self.f_folder:
            gui.add_markdown("Position of the box's centre and its size, in cm; the hand's turn in degrees "
                             "about the world's x, y and z axes (x points away from the robot, z up). "
                             "Type, then press **Apply typed values**.")
            self.f_pos = [gui.add_number(f"{a} (cm)", 0.0, step=0.5) for a in ("x", "y", "z")]
            self.f_size = [gui.add_number(f"size {a} (cm)", 5.0, min=1.0, max=150.0, step=0.5)
                           for a in ("x", "y", "z")]
            self.f_rpy = [gui.add_number(f"{a} (deg)", 0.0, min=-180.0, max=180.0, step=5.0)
                          for a in ("roll", "pitch", "yaw")]
            self.b_apply = gui.add_button("Apply typed values", icon="check")
        self.b_apply.on_click(lambda ev: self._apply_fields())
        # preview and camera
        self.p_folder = gui.add_folder("Check the skill")
        with self.p_folder:
            self.b_preview = gui.add_button("Preview", color="blue", icon="player-play",
                                            hint="The robot plans a motion through your keyframes and shows it")
            self.p_msg = gui.add_html("")
        self.b_preview.on_click(lambda ev: self.fe.preview(self.client))
        self.c_folder = gui.add_folder("View", expand_by_default=True)
        with self.c_folder:
            self.b_view = gui.add_button_group("Camera", ["Reset view", "Top view"])
        self.b_view.on_click(lambda ev: self.fe.camera(self.client, "top" if ev.target.value == "Top view" else "task"))
        self.s_folder = gui.add_folder(None)
        self.closing = gui.add_html("", visible=False)
        self.hand = HandGuide(client.scene, fe.world, fe.send_qpos, lock=fe.lock)
        self.editor = BoxEditor(client.scene, fe.boxes, fe.gui_edit)

    # -- actions ---------------------------------------------------------------------------------
    def _reorder(self, d: int) -> None:
        v = self.fe.view
        sel = v.get("selected")
        if sel is None:
            self.fe.say("Select a keyframe first (click its box or its row).")
            return
        self.fe.act(R.GuiReorder(sel, sel + d))

    def _apply_fields(self) -> None:
        """Send what the participant changed: a field left as shown keeps its exact value (the
        fields show rounded values, which must not become edits of their own)."""
        v = self.fe.view
        sel = v.get("selected")
        kfs = (v.get("skill") or {}).get("keyframes") or []
        if sel is None or sel >= len(kfs) or self._shown is None:
            self.fe.say("Select a keyframe first (click its box or its row).")
            return
        k = kfs[sel]
        shown_pos, shown_size, shown_rpy = self._shown

        def typed(fields, shown, exact, scale):
            vals = [float(f.value) for f in fields]
            changed = [abs(a - b) > 1e-9 for a, b in zip(vals, shown)]
            return any(changed), [a / scale if c else e for a, c, e in zip(vals, changed, exact)]

        moved, center = typed(self.f_pos, shown_pos, k["center"], 100.0)
        resized, size = typed(self.f_size, shown_size, k["half_extents"], 200.0)
        turned, rpy = typed(self.f_rpy, shown_rpy, geometry.rpy_deg(k["orientation"]), 1.0)
        done = False
        if moved:
            done |= self.fe.act(R.GuiMove(center, index=sel))
        if resized:
            done |= self.fe.act(R.GuiResize([max(h, 0.005) for h in size], index=sel))
        if turned:
            done |= self.fe.act(R.GuiRotate(orientation=list(geometry.from_rpy_deg(*rpy)), index=sel))
        if not (moved or resized or turned):
            self.fe.say("Nothing to apply: type a new value first.")
        self._fields_key = ""

    # -- drawing the view ------------------------------------------------------------------------
    def update(self, v: dict) -> None:
        phase, mode = v["phase"], v.get("mode")
        teaching = phase in ("practice", "teaching") and not v.get("locked")
        editing = teaching and (mode == "gui" or (mode == "kgui" and v.get("editor_open")))
        kin = teaching and mode in ("kinesthetic", "kgui") and not editing
        paused = bool(v.get("paused"))
        key = (phase, v.get("position"), v.get("condition"), v.get("task"), editing, kin, bool(v.get("locked")))
        if key != self._key:
            self._key = key
            self._enter(v, editing, kin)
        self._banner(v)
        text, kind, preview = self.fe.message_for_page()
        self.msg.content = "" if preview else _msg_html(text, kind)
        self.p_msg.content = _msg_html(text, kind) if preview else ""
        self.hand.set_enabled(kin and not paused and not self.fe.animating)
        if kin:
            self._kin(v, paused)
        if editing:
            self._editor(v, paused)
        self.feedback.update(v)

    def _enter(self, v: dict, editing: bool, kin: bool) -> None:
        phase = v["phase"]
        self.instructions.content = v.get("instructions") or ""
        self.howto.content = HOW_TO["gui"] if editing else (HOW_TO["kinesthetic"] if kin else "")
        self.k_folder.visible = kin
        self.b_edit.visible = kin and v.get("mode") == "kgui"
        self.g_folder.visible = self.f_folder.visible = editing
        self.p_folder.visible = editing
        self.c_folder.visible = phase in ("practice", "teaching")
        self._list_key = self._fields_key = ""
        if not editing:
            self.editor.remove()
        if self.survey is not None:
            self.survey.remove()
            self.survey = None
        if phase in ("survey", "final_survey"):
            names = {c.id: c.name for c in self.fe.runner.protocol.conditions}
            with self.s_folder:
                self.survey = SurveyForm(self.gui, v.get("questions") or [], names, self.fe.answer)
        done = phase == "done"
        for h in (self.banner, self.instructions, self.howto, self.msg):
            h.visible = not done
        self.closing.visible = done
        if done:
            self.closing.content = (
                "<div style='padding:18px;font-size:1.15em;line-height:1.5'><h2>Thank you!</h2>"
                "<p>The session is complete and everything you did has been saved.</p>"
                "<p>Please tell the experimenter that you have finished. You may close this page.</p></div>")
        self.hand.snap()

    def _banner(self, v: dict) -> None:
        phase = v["phase"]
        title = PHASE_TITLES.get(phase, phase)
        cond = v.get("condition")
        name = self.fe.condition_name(cond) if cond else ""
        parts = [f"<b>{html.escape(title)}</b>"]
        if name and phase in ("practice", "teaching", "survey"):
            parts.append(f"mode: <b>{html.escape(name)}</b>")
        if phase in ("practice", "teaching") and v.get("task"):
            parts.append(f"task: {html.escape(str(v['task']))}")
        color, extra = "#e8f0fe", ""
        if phase == "teaching":
            parts.append(f"time left: <b>{fmt_time(v.get('remaining_s'))}</b>")
            if v.get("warned"):
                color, extra = "#fff3cd", "<br>Time is nearly up: please finish teaching."
        if v.get("locked"):
            color, extra = "#f8d7da", "<br>Time is up: teaching of this skill is over. The experimenter will go on."
        if v.get("paused"):
            color, extra = "#fff3cd", "<br>Paused by the experimenter: please wait."
        if phase == "introduction":
            extra = "<br>Please read this. The experimenter will start when you are ready."
        if phase in ("survey", "final_survey"):
            extra = "<br>Please answer the questions below. Tell the experimenter when you are done."
        content = (f"<div style='background:{color};padding:8px 10px;border-radius:6px;line-height:1.45;"
                   f"overflow-wrap:normal;word-break:normal'>{' · '.join(parts)}{extra}</div>")
        if content != self._status:
            self._status = content
            self.banner.content = content

    def _kin(self, v: dict, paused: bool) -> None:
        cur = v.get("current_demonstration")
        n = v.get("demonstrations", 0)
        if cur is not None:
            s = f"**Demonstration {n + 1}** in progress: {len(cur)} keyframe(s) recorded."
        else:
            s = f"{n} demonstration(s) finished. Press **New demonstration** to give another."
        if self.hand.unreachable and self.hand.dragging:
            s += "\n\nThe hand cannot reach there: the arm goes as far as it can."
        self.k_status.content = s
        self.b_hand.label = "Open hand" if v.get("hand") == "closed" else "Close hand"
        for b in (self.b_new, self.b_record, self.b_hand, self.b_end, self.b_discard, self.b_edit):
            b.disabled = paused
        self.b_new.disabled = paused or cur is not None
        self.b_end.disabled = self.b_discard.disabled = paused or cur is None

    def _editor(self, v: dict, paused: bool) -> None:
        kfs = (v.get("skill") or {}).get("keyframes") or []
        sel = v.get("selected")
        key = repr((kfs, sel))
        if key != self._list_key:
            self._list_key = key
            for r in self.rows:
                r.remove()
            self.rows = []
            with self.list_folder:
                for i, k in enumerate(kfs):
                    hand = "hand closed" if k.get("hand") == "closed" else "hand open"
                    b = self.gui.add_button(f"{'▶ ' if i == sel else ''}Keyframe {i + 1} · {hand}",
                                            color="orange" if i == sel else "gray")
                    b.on_click(lambda ev, i=i: self.fe.act(R.GuiSelect(i)))
                    self.rows.append(b)
            self.list_md.content = ("No keyframes yet: press **Create keyframe**." if not kfs else
                                    "The robot goes through the keyframes in this order. Click one to select it.")
        has = sel is not None and sel < len(kfs)
        self.b_delete.disabled = self.b_khand.disabled = paused or not has
        self.b_up.disabled = paused or not has or sel == 0
        self.b_down.disabled = paused or not has or sel >= len(kfs) - 1
        self.b_undo.disabled = paused or not v.get("can_undo", False)
        self.b_create.disabled = paused
        self.b_preview.disabled = paused or not kfs or bool(v.get("preview_pending"))
        self.b_preview.label = "Planning..." if v.get("preview_pending") else "Preview"
        self.f_folder.visible = has
        if has:
            k = kfs[sel]
            self.b_khand.label = "Open hand here" if k.get("hand") == "closed" else "Close hand here"
            fkey = repr((sel, k))
            if fkey != self._fields_key:
                self._fields_key = fkey
                shown = ([round(100 * float(x), 1) for x in k["center"]],
                         [round(200 * float(x), 1) for x in k["half_extents"]],
                         # whole degrees: the fields show no decimals (step 5), and -0.4 showed as "-0"
                         [float(round(float(x))) for x in geometry.rpy_deg(k["orientation"])])
                for fields, vals in zip((self.f_pos, self.f_size, self.f_rpy), shown):
                    for f, x in zip(fields, vals):
                        f.value = x
                self._shown = shown
        if paused or self.fe.animating:
            self.editor.show(None, None)
        else:
            self.editor.show(sel if has else None, kfs[sel] if has else None)
        self.editor.step()

    def remove(self) -> None:
        self.hand.remove()
        self.editor.remove()
        self.feedback.remove()
        try:
            self.gui.reset()
        except Exception:
            pass


def _msg_html(text: str, kind: str) -> str:
    if not text:
        return ""
    color = {"error": "#f8d7da", "ok": "#d1e7dd"}.get(kind, "#eef")
    return (f"<div style='background:{color};padding:8px 10px;border-radius:6px;line-height:1.45;"
            f"overflow-wrap:normal;word-break:normal'>{html.escape(text)}</div>")


class SpectatorPage:
    """A second tab: sees the robot and the boxes, controls nothing."""

    def __init__(self, client, fe: "Frontend"):
        self.client = client
        self.note = client.gui.add_markdown(
            "**This session is open in another tab.** This tab only shows the robot. To work here, close the "
            "other tab and reload this one.")

    def update(self, v: dict) -> None:
        pass

    def remove(self) -> None:
        try:
            self.client.gui.reset()
        except Exception:
            pass

