"""The participant's page: what the one tab in control sees and can do.

It has no control that ends, skips, pauses or quits anything (those are the experimenter's:
`experimenter.py`). What it shows follows the runner's view: the phase and the time left, the
protocol's instructions plus a fixed line that names this page's own controls (so the page
does not depend on the protocol's wording), and the controls the mode's capabilities in the view
call for (study.session.modes; the page never compares mode names):

- `can_demonstrate` (K, and K-GUI before the editor): the hand gizmo (`kinesthetic.HandGuide`) and the
  buttons New demonstration, Record keyframe, Open/Close hand, End demonstration, Discard
  (`can_open_editor`, K-GUI: also Edit the keyframes);
- `editing` (G, and K-GUI's editor): the list of keyframes (a row selects, as does one click on a box),
  the selected box's gizmo and face handles (`editor.BoxEditor`), typed values (x/y/z and size in
  cm, the hand's roll/pitch/yaw in degrees about the world axes) with Apply, Create, Delete,
  Move up/down, Open/Close hand, Undo; the selected keyframe's hand orientations
  (`orientations.OrientationList`: select one, Add orientation, Remove orientation);
- Preview (G and K-GUI's editor), the camera buttons (reset view, top view);
- surveys as forms (`surveys.SurveyForm`) and, at the end, a thank-you screen.

Every action goes to the runner through `Frontend.act`, which shows a refusal as a message.
"""

from __future__ import annotations

import html

import numpy as np

from study import runner as R
from study.teach import geometry, layout
from study.teach.editor import BoxEditor
from study.teach.feedback_panel import FeedbackPanel
from study.teach.host import PageHost
from study.teach.kinesthetic import HandGuide
from study.teach.orientations import OrientationList, orientations_of
from study.session.steps import SURVEY_PHASES
from study.session.view import View
from study.teach.surveys import SurveyForm

#: the page's own line for each set of controls: moving the arm, editing the boxes
HOW_TO = {
    "arm": ("**How to move the arm:** drag the coloured arrows on the robot's hand to move it, and the "
                    "rings to turn it. Press **New demonstration**, then **Record keyframe** at each important "
                    "pose, and **End demonstration** when you are done. **Open hand / Close hand** opens or closes "
                    "the fingers."),
    "editor": ("**How to edit:** click a box (or its row below) to select it. Drag its coloured squares to move it "
            "and its rings to turn it; drag the arrows on its faces to make it bigger or smaller. "
            "**Create keyframe** adds a box, **Preview** shows the robot trying the skill."),
}
FIELD_HINTS = {
    "pos": "The box's centre in cm, in the world's axes: x away from the robot, y to its left, z up.",
    "size": "The box's size in cm along its own axes.",
    "turn": "The hand's turn in degrees about the world's x, y and z axes. Type, then press Apply typed values.",
}
PHASE_TITLES = {"introduction": "Welcome", "practice": "Practice", "teaching": "Teaching",
                "before_survey": "First questions", "survey": "Questions", "final_survey": "Last questions",
                "done": "Thank you"}


def fmt_time(s: float | None) -> str:
    """Seconds as m:ss (rounded; None and negatives read as 0), e.g. 605 -> '10:05'."""
    s = max(0, int(round(float(s or 0))))
    return f"{s // 60}:{s % 60:02d}"


class ParticipantPage:
    """The controls of the tab in control: instructions, the timer, kinesthetic buttons and hand gizmo,
    the c-keyframe editor, surveys and live feedback, drawn from the runner's view."""

    def __init__(self, client, fe: PageHost):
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
        self.text = gui.add_html("")  # the protocol's instructions and the page's own line (may scroll)
        self.msg = gui.add_html("", visible=False)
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
            self.b_edit = gui.add_button("Edit the keyframes", color="indigo", icon="edit",
                                         hint="Open the learned keyframes in the editor (after one demonstration)")
            # K-GUI's editor is one way: the page asks before it opens
            self.edit_ask = gui.add_markdown("**Open the editor now?** After this you correct the learned "
                                             "keyframes; you cannot give more demonstrations.", visible=False)
            self.b_edit_yes = gui.add_button("Yes, edit the keyframes", color="indigo", icon="check", visible=False)
            self.b_edit_no = gui.add_button("Not yet", color="gray", icon="x", visible=False)
        self.b_new.on_click(lambda ev: self.fe.act(R.DemonstrationStarted()))
        self.b_record.on_click(lambda ev: self.fe.record_keyframe())
        self.b_hand.on_click(lambda ev: self.fe.act(R.HandToggled()))
        self.b_end.on_click(lambda ev: self.fe.act(R.DemonstrationEnded()))
        self.b_discard.on_click(lambda ev: self.fe.act(R.DemonstrationDiscarded()))
        self.b_edit.on_click(lambda ev: self._ask_edit(True))
        self.b_edit_no.on_click(lambda ev: self._ask_edit(False))
        self.b_edit_yes.on_click(lambda ev: (self._ask_edit(False), self.fe.act(R.OpenEditor())))
        self._asking = False
        # GUI editor: the list (its own scroll bar when it is long), then its actions, always in view
        self.g_folder = gui.add_folder("Keyframes")
        with self.g_folder:
            self.list_md = gui.add_html("")
            self.list_folder = gui.add_folder(None)
            self.rows: list = []
        self.a_folder = gui.add_folder(None)
        with self.a_folder:
            self.b_create = gui.add_button("Create keyframe", color="green", icon="square-plus")
            self.b_delete = gui.add_button("Delete keyframe", color="red", icon="trash")
            self.b_up = gui.add_button("Move up (earlier)", icon="arrow-up")
            self.b_down = gui.add_button("Move down (later)", icon="arrow-down")
            self.b_khand = gui.add_button("Close hand here", icon="hand-grab")
            self.b_undo = gui.add_button("Undo last change", icon="arrow-back-up")
            self.orient = OrientationList(gui, fe)  # the selected keyframe's hand orientations (issue 27)
        self.b_create.on_click(lambda ev: self.fe.create_keyframe(self.client))
        self.b_delete.on_click(lambda ev: self.fe.act(R.GuiDelete()))
        self.b_up.on_click(lambda ev: self._reorder(-1))
        self.b_down.on_click(lambda ev: self._reorder(+1))
        self.b_khand.on_click(lambda ev: self.fe.act(R.HandToggled()))
        self.b_undo.on_click(lambda ev: self.fe.act(R.GuiUndo()))
        self.f_folder = gui.add_folder("Type exact values (cm, degrees)", expand_by_default=False)
        with self.f_folder:
            # (what the fields mean is their hint: the panel has no room for a paragraph)
            self.f_pos = [gui.add_number(f"{a} (cm)", 0.0, step=0.5, hint=FIELD_HINTS["pos"]) for a in ("x", "y", "z")]
            self.f_size = [gui.add_number(f"size {a} (cm)", 5.0, min=1.0, max=150.0, step=0.5, hint=FIELD_HINTS["size"])
                           for a in ("x", "y", "z")]
            self.f_rpy = [gui.add_number(f"{a} (deg)", 0.0, min=-180.0, max=180.0, step=5.0, hint=FIELD_HINTS["turn"])
                          for a in ("roll", "pitch", "yaw")]
            self.b_apply = gui.add_button("Apply typed values", icon="check")
        self.b_apply.on_click(lambda ev: self._apply_fields())
        # preview and camera
        self.p_folder = gui.add_folder(None)
        with self.p_folder:
            self.b_preview = gui.add_button("Preview", color="blue", icon="player-play",
                                            hint="The robot plans a motion through your keyframes and shows it")
            self.p_msg = gui.add_html("", visible=False)  # (`layout.MSG_CLASS`: may scroll)
        self.b_preview.on_click(lambda ev: self.fe.preview(self.client))
        self.c_folder = gui.add_folder(None)
        with self.c_folder:
            self.b_view = gui.add_button_group("Camera", ["Reset view", "Top view"])
        self.b_view.on_click(lambda ev: self.fe.camera(self.client, "top" if ev.target.value == "Top view" else "task"))
        self.s_folder = gui.add_folder(None)
        self.closing = gui.add_html("", visible=False)
        # two buttons to a row, three fields to a row: the panel fits an 800-px screen (issue 22)
        gui.add_html(layout.columns_style([self.b_new, self.b_record, self.b_hand, self.b_end, self.b_create,
                                           self.b_delete, self.b_up, self.b_down, self.b_khand, self.b_undo,
                                           self.orient.b_add, self.orient.b_remove])
                     + layout.columns_style([*self.f_pos, *self.f_size, *self.f_rpy], 3))
        self.hand = HandGuide(client.scene, fe.world, fe.send_qpos, lock=fe.lock)
        self.editor = BoxEditor(client.scene, fe.boxes, fe.gui_edit)
        # the editor's handles fit the tab's line of sight (no edge-on rings over the face arrows)
        client.camera.on_update(lambda cam: self.editor.set_view(np.subtract(cam.look_at, cam.position)))

    # -- actions ---------------------------------------------------------------------------------
    def _ask_edit(self, on: bool) -> None:
        """K-GUI: "Edit the keyframes" first asks (the editor cannot be left for more demonstrations)."""
        self._asking = on
        self._kin_buttons(self.fe.view)

    def _reorder(self, d: int) -> None:
        v = self.fe.view
        sel = v.selected
        if sel is None:
            self.fe.say("Select a keyframe first (click its box or its row).")
            return
        self.fe.act(R.GuiReorder(sel, sel + d))

    def _apply_fields(self) -> None:
        """Send what the participant changed: a field left as shown keeps its exact value (the
        fields show rounded values, which must not become edits of their own)."""
        v = self.fe.view
        sel = v.selected
        kfs = (v.skill or {}).get("keyframes") or []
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
        m = min(int(v.selected_orientation or 0), len(orientations_of(k)) - 1)
        turned, rpy = typed(self.f_rpy, shown_rpy, geometry.rpy_deg(orientations_of(k)[m]), 1.0)
        done = False
        if moved:
            done |= self.fe.act(R.GuiMove(center, index=sel))
        if resized:
            done |= self.fe.act(R.GuiResize([max(h, 0.005) for h in size], index=sel))
        if turned:
            done |= self.fe.act(R.GuiRotate(orientation=list(geometry.from_rpy_deg(*rpy)), index=sel,
                                            orientation_index=m))
        if not (moved or resized or turned):
            self.fe.say("Nothing to apply: type a new value first.")
        self._fields_key = ""

    # -- drawing the view ------------------------------------------------------------------------
    def update(self, v: View) -> None:
        """Redraw the page from view `v` (only what changed): phase, mode, timer, controls, editor."""
        phase = v.phase
        teaching = phase in ("practice", "teaching") and not v.locked
        editing = teaching and bool(v.editing)
        kin = teaching and bool(v.can_demonstrate)
        paused = bool(v.paused)
        key = (phase, v.position, v.condition, v.task, editing, kin, bool(v.locked))
        if key != self._key:
            self._key = key
            self._enter(v, editing, kin)
        self._banner(v)
        text, kind, preview = self.fe.message_for_page()
        _show(self.msg, "" if preview else _msg_html(text, kind))
        _show(self.p_msg, _msg_html(text, kind) if preview else "")
        self.hand.set_enabled(kin and not paused and not self.fe.animating)
        if kin:
            self._kin(v, paused)
        if editing:
            self._editor(v, paused)
        self.feedback.update(v)

    def _enter(self, v: View, editing: bool, kin: bool) -> None:
        phase = v.phase
        howto = HOW_TO["editor"] if editing else (HOW_TO["arm"] if kin else "")
        _show(self.text, _text_html(v.instructions or "", howto))
        self.k_folder.visible = kin
        self._asking = False
        self.g_folder.visible = self.a_folder.visible = self.f_folder.visible = editing
        self.p_folder.visible = editing
        self.c_folder.visible = phase in ("practice", "teaching")
        self._list_key = self._fields_key = ""
        if not editing:
            self.editor.remove()
        if self.survey is not None:
            self.survey.remove()
            self.survey = None
        if phase in SURVEY_PHASES:
            names = {c.id: c.name for c in self.fe.runner.protocol.conditions}
            with self.s_folder:
                self.survey = SurveyForm(self.gui, v.questions or [], names, self.fe.answer,
                                         v.answers or {})
        done = phase == "done"
        self.banner.visible = not done
        if done:
            self.text.visible = self.msg.visible = False
        self.closing.visible = done
        if done:
            self.closing.content = (
                "<div style='padding:18px;font-size:1.15em;line-height:1.5'><h2>Thank you!</h2>"
                "<p>The session is complete and everything you did has been saved.</p>"
                "<p>Please tell the experimenter that you have finished. You may close this page.</p></div>")
        self.hand.snap()

    def _banner(self, v: View) -> None:
        phase = v.phase
        title = PHASE_TITLES.get(phase, phase)
        cond = v.condition
        name = self.fe.condition_name(cond) if cond else ""
        parts = [f"<b>{html.escape(title)}</b>"]
        if name and phase in ("practice", "teaching", "survey"):
            parts.append(f"mode: <b>{html.escape(name)}</b>")
        if phase in ("practice", "teaching") and v.task:
            parts.append(f"task: {html.escape(str(v['task']))}")
        color, extra = "#e8f0fe", ""
        if phase == "teaching":
            parts.append(f"time left: <b>{fmt_time(v.get('remaining_s'))}</b>")
            if v.warned:
                color, extra = "#fff3cd", "<br>Time is nearly up: please finish teaching."
        if v.locked:
            color, extra = "#f8d7da", "<br>Time is up: teaching of this skill is over. The experimenter will go on."
        if v.paused:
            color, extra = "#fff3cd", "<br>Paused by the experimenter: please wait."
        if phase == "introduction":
            extra = "<br>Please read this. The experimenter will start when you are ready."
        if phase in SURVEY_PHASES:
            extra = "<br>Please answer the questions below. Tell the experimenter when you are done."
        content = (f"<div class='{layout.BANNER_CLASS}' style='background:{color};padding:6px 10px;"
                   "border-radius:6px;line-height:1.4;"
                   f"overflow-wrap:normal;word-break:normal'>{' · '.join(parts)}{extra}</div>")
        if content != self._status:
            self._status = content
            self.banner.content = content

    def _kin(self, v: View, paused: bool) -> None:
        cur = v.current_demonstration
        n = v.demonstrations
        if cur is not None:
            s = f"**Demonstration {n + 1}** in progress: {len(cur)} keyframe(s) recorded."
        else:
            s = f"{n} demonstration(s) finished. Press **New demonstration** to give another."
        if self.hand.unreachable and self.hand.dragging:
            s += "\n\nThe hand cannot reach there: the arm goes as far as it can."
        self.k_status.content = s
        self.b_hand.label = "Open hand" if v.hand == "closed" else "Close hand"
        self._kin_buttons(v)

    def _kin_buttons(self, v: View) -> None:
        """Each button's state set once, to its final value (viser sends only a changed value; this
        used to set End/Discard enabled, then disabled, every loop: 30-60 messages a second)."""
        paused = bool(v.paused)
        cur = v.current_demonstration
        opens = bool(v.can_open_editor)  # K-GUI: the editor opens on what was demonstrated
        asking = self._asking and opens
        self.b_new.disabled = paused or cur is not None
        self.b_record.disabled = self.b_hand.disabled = paused
        self.b_end.disabled = self.b_discard.disabled = paused or cur is None
        # the editor opens on what was demonstrated: not before a finished demonstration
        self.b_edit.disabled = paused or cur is not None or not v.demonstrations
        self.b_edit.visible = opens and not asking
        self.edit_ask.visible = self.b_edit_yes.visible = self.b_edit_no.visible = asking
        self.b_edit_yes.disabled = paused

    def _editor(self, v: View, paused: bool) -> None:
        kfs = (v.skill or {}).get("keyframes") or []
        sel = v.selected
        key = repr((kfs, sel))
        if key != self._list_key:
            self._list_key = key
            # rows kept and relabelled in place (a row is its position in the order); only the
            # surplus ones are added or removed
            while len(self.rows) > len(kfs):
                self.rows.pop().remove()
            with self.list_folder:
                while len(self.rows) < len(kfs):
                    i = len(self.rows)
                    b = self.gui.add_button(f"Keyframe {i + 1}", color="gray")
                    b.on_click(lambda ev, i=i: self.fe.act(R.GuiSelect(i)))
                    self.rows.append(b)
            for i, (k, b) in enumerate(zip(kfs, self.rows)):
                hand = "hand closed" if k.get("hand") == "closed" else "hand open"
                b.label = f"{'▶ ' if i == sel else ''}Keyframe {i + 1} · {hand}"
                b.color = "orange" if i == sel else "gray"
            self.list_md.content = (f"<div class='{layout.LIST_CLASS}' style='font-size:0.875em;padding:0 2px'>"
                                    + ("No keyframes yet: press <b>Create keyframe</b>." if not kfs else
                                       "In the order the robot goes through them. Click one to select it.")
                                    + "</div>")
        has = sel is not None and sel < len(kfs)
        self.b_delete.disabled = self.b_khand.disabled = paused or not has
        self.b_up.disabled = paused or not has or sel == 0
        self.b_down.disabled = paused or not has or sel >= len(kfs) - 1
        self.b_undo.disabled = paused or not v.can_undo
        self.b_create.disabled = paused
        self.b_preview.disabled = paused or not kfs or bool(v.preview_pending)
        self.b_preview.label = "Planning..." if v.preview_pending else "Preview"
        self.f_folder.visible = has
        m = int(v.selected_orientation or 0)
        self.orient.update(kfs[sel] if has else None, m, paused)
        if has:
            k = kfs[sel]
            m = min(m, len(orientations_of(k)) - 1)
            self.b_khand.label = "Open hand here" if k.get("hand") == "closed" else "Close hand here"
            fkey = repr((sel, k, m))
            if fkey != self._fields_key:
                self._fields_key = fkey
                shown = ([round(100 * float(x), 1) for x in k["center"]],
                         [round(200 * float(x), 1) for x in k["half_extents"]],
                         # whole degrees: the fields show no decimals (step 5), and -0.4 showed as "-0"
                         [float(round(float(x))) for x in geometry.rpy_deg(orientations_of(k)[m])])
                for fields, vals in zip((self.f_pos, self.f_size, self.f_rpy), shown):
                    for f, x in zip(fields, vals):
                        f.value = x
                self._shown = shown
        if paused or self.fe.animating:
            self.editor.show(None, None)
        else:
            self.editor.show(sel if has else None, kfs[sel] if has else None, m)
        self.editor.step()

    def remove(self) -> None:
        """Take the hand gizmo, the editor, the feedback panel and every control off this tab."""
        self.hand.remove()
        self.editor.remove()
        self.feedback.remove()
        try:
            self.gui.reset()
        except Exception:
            pass


def _show(h, content: str) -> None:
    """An HTML block with this content, hidden when empty (an empty block is a white gap)."""
    h.content = content
    h.visible = bool(content)


def _text_html(*parts: str) -> str:
    """The protocol's instructions and the page's own line as one block (`layout.TEXT_CLASS`: it
    gets its own scroll bar if the panel would not fit otherwise). `**bold**` is kept."""
    import re

    paras = []
    for part in parts:
        for p in re.split(r"\n\s*\n", part.strip()):
            if p.strip():
                t = html.escape(p.strip())
                t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t).replace("\n", " ")
                paras.append(f"<p>{t}</p>")
    if not paras:
        return ""
    return (f"<div class='{layout.TEXT_CLASS}' style='font-size:0.875em;line-height:1.4;padding:0 4px'>"
            + "".join(paras) + "</div>")


def _msg_html(text: str, kind: str) -> str:
    if not text:
        return ""
    color = {"error": "#f8d7da", "ok": "#d1e7dd"}.get(kind, "#eef")
    return (f"<div class='{layout.MSG_CLASS}' style='background:{color};padding:6px 10px;border-radius:6px;line-height:1.4;font-size:0.9em;"
            f"overflow-wrap:normal;word-break:normal'>{html.escape(text)}</div>")


class SpectatorPage:
    """A second tab: sees the robot and the boxes, controls nothing."""

    def __init__(self, client, fe: PageHost):
        self.client = client
        self.note = client.gui.add_markdown(
            "**This session is open in another tab.** This tab only shows the robot. To work here, close the "
            "other tab and reload this one.")

    def update(self, v: dict) -> None:
        """Nothing to redraw: a spectator sees only the 3D scene, which the front end draws."""
        pass

    def remove(self) -> None:
        """Take the spectator's note off the tab."""
        try:
            self.client.gui.reset()
        except Exception:
            pass

