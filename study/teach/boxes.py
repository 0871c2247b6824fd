"""The skill drawn in the scene: c-keyframe boxes, the hand's direction in each, numbered labels,
and the keyframes recorded in the demonstrations so far.

Drawn on the shared scene (every tab sees them); `Boxes.draw(view)` redraws only when the skill,
the selection, the highlighted failure or the recorded keyframes changed. A click on a box calls
`on_click(index, client_id)` (the page decides whether that tab may select).
"""

from __future__ import annotations

import json
from typing import Callable

import numpy as np

from study.teach import geometry
from study.teach.handles import remove_all

BOX = (70, 130, 235)
SELECTED = (255, 150, 20)
FAILED = (230, 40, 40)
DEMO_COLORS = [(120, 120, 230), (160, 90, 200), (60, 160, 160), (200, 120, 60), (90, 90, 90)]
CURRENT = (40, 190, 70)
ROOT = "/skill"


#: labels closer than this (m, horizontally) and at about one height are stacked upwards
LABEL_CLEAR_M = 0.07
LABEL_STEP_M = 0.035


def label_spots(kfs: list[dict], selected: int | None) -> list[np.ndarray]:
    """Where each c-keyframe's label goes: above its box (above the rings when selected), raised
    by LABEL_STEP_M while it would lie on a label placed before it (lower boxes first)."""
    want = []
    for i, k in enumerate(kfs):
        top = float(np.max(np.abs(geometry.matrix(k["rotation"])) @ np.asarray(k["half_extents"], float)))
        want.append(np.asarray(k["center"], float) + [0.0, 0.0, top + (0.2 if i == selected else 0.04)])
    placed: dict[int, np.ndarray] = {}
    for i in sorted(range(len(want)), key=lambda j: (want[j][2], j)):
        p = want[i].copy()
        while any(np.linalg.norm(p[:2] - q[:2]) < LABEL_CLEAR_M and abs(p[2] - q[2]) < LABEL_STEP_M
                  for q in placed.values()):
            p[2] += LABEL_STEP_M
        placed[i] = p
    return [placed[i] for i in range(len(want))]


class Boxes:
    """The skill's boxes, hand arrows, labels and recorded keyframes on the shared scene (module docstring);
    `on_click(index, client_id)` hears a click on a box."""

    def __init__(self, scene_api, on_click: Callable[[int, int], None]):
        self.api = scene_api
        self.on_click = on_click
        self.nodes: list = []
        self.box_nodes: dict[int, object] = {}
        self._key = ""
        self.failed: int | None = None
        self.hidden: set[int] = set()
        self._gen = 0
        #: one label per c-keyframe, kept across redraws and moved in place (re-created labels
        #: showed at stale places for seconds after an edit, and lay on top of each other)
        self.labels: dict[int, object] = {}
        self._label_at: dict[int, np.ndarray] = {}
        self._kfs: list = []
        self._sel = None

    def draw(self, view: dict, force: bool = False, clickable: bool = True) -> None:
        """Redraw if anything shown changed. Boxes are clickable only where clicking selects (the
        editor): elsewhere a click on a box would take the pointer from the hand's gizmo."""
        skill = view.get("skill") or {}
        kfs = skill.get("keyframes") or []
        recorded = [[k["position"] for k in d] for d in view.get("demonstration_keyframes") or []]
        current = [k["position"] for k in (view.get("current_demonstration") or [])]
        sel = view.get("selected")
        key = json.dumps([kfs, recorded, current, sel, self.failed, sorted(self.hidden), clickable], sort_keys=True)
        if key == self._key and not force:
            return
        self._key = key
        self.clear()
        self._gen += 1  # fresh node names: no callback of a removed node under a re-added name
        for i, k in enumerate(kfs):
            self._box(i, k, sel == i, clickable)
        self._kfs, self._sel = kfs, sel
        self._place_labels()
        for d, pts in enumerate(recorded):
            for j, p in enumerate(pts):
                self.nodes.append(self.api.add_icosphere(f"{ROOT}/g{self._gen}/rec/d{d}_{j}", radius=0.012,
                                                         color=DEMO_COLORS[d % len(DEMO_COLORS)],
                                                         position=tuple(p), cast_shadow=False))
        for j, p in enumerate(current):
            self.nodes.append(self.api.add_icosphere(f"{ROOT}/g{self._gen}/rec/cur_{j}", radius=0.015, color=CURRENT,
                                                     position=tuple(p), cast_shadow=False))
            self.nodes.append(self.api.add_label(f"{ROOT}/g{self._gen}/rec/cur_{j}_label", f"keyframe {j + 1}",
                                                 position=tuple(np.asarray(p) + [0, 0, 0.035])))

    def _box(self, i: int, k: dict, selected: bool, clickable: bool) -> None:
        color = FAILED if self.failed == i else (SELECTED if selected else BOX)
        dims = tuple(2 * float(h) for h in k["half_extents"])
        box = self.api.add_box(f"{ROOT}/g{self._gen}/box{i}", color=color, dimensions=dims,
                               opacity=0.55 if (selected or self.failed == i) else 0.32,
                               position=tuple(k["center"]), wxyz=tuple(k["rotation"]), cast_shadow=False,
                               receive_shadow=False, visible=i not in self.hidden)
        if clickable and not selected:  # the selected box's own handles lie inside it: let them have the pointer
            box.on_click(lambda ev, i=i: self.on_click(i, ev.client_id))
        self.box_nodes[i] = box
        self.nodes.append(box)
        edges = self.api.add_box(f"{ROOT}/g{self._gen}/box{i}_edges", color=color, dimensions=dims, wireframe=True,
                                 position=tuple(k["center"]), wxyz=tuple(k["rotation"]),
                                 visible=i not in self.hidden)
        self.nodes.append(edges)
        # the hand's approach direction (the tool's z axis) and its state, from the box centre: one
        # arrow per orientation the c-keyframe allows (issue 27)
        c = np.asarray(k["center"], float)
        zs = [geometry.matrix(q)[:, 2] for q in (k.get("orientations") or [k["orientation"]])]
        self.nodes.append(self.api.add_arrows(f"{ROOT}/g{self._gen}/box{i}_hand",
                                              np.array([[c, c + 0.07 * z] for z in zs]),
                                              (40, 40, 40), shaft_radius=0.004, head_radius=0.01,
                                              head_length=0.02))

    def _place_labels(self, moved: dict[int, dict] | None = None) -> None:
        """Each box's numbered label above it ("2 · hand closed"), raised above the selected box's
        rings, and stacked upwards where two would overlap; labels of boxes gone are removed."""
        kfs = [dict(k, **(moved or {}).get(i, {})) for i, k in enumerate(self._kfs)]
        spots = label_spots(kfs, self._sel)
        for i in [i for i in self.labels if i >= len(kfs)]:
            remove_all([self.labels.pop(i)])
            self._label_at.pop(i, None)
        for i, (k, at) in enumerate(zip(kfs, spots)):
            text = f"{i + 1} · {'hand closed' if k.get('hand') == 'closed' else 'hand open'}"
            lab = self.labels.get(i)
            if lab is None:
                self.labels[i] = self.api.add_label(f"{ROOT}/label{i}", text, position=tuple(map(float, at)),
                                                    visible=i not in self.hidden)
            else:
                lab.text = text
                if not np.allclose(self._label_at.get(i, at + 1), at, atol=1e-4):
                    lab.position = tuple(map(float, at))
                lab.visible = i not in self.hidden
            self._label_at[i] = at

    def preview_box(self, i: int, center, rotation, half_extents) -> None:
        """Show box i at a pose being dragged (before the edit reaches the runner); its label goes along."""
        b = self.box_nodes.get(i)
        if b is None:
            return
        b.position = tuple(map(float, center))
        b.wxyz = tuple(map(float, rotation))
        b.dimensions = tuple(2 * float(h) for h in half_extents)
        if i < len(self._kfs):
            self._place_labels({i: {"center": list(map(float, center)), "rotation": list(map(float, rotation)),
                                    "half_extents": list(map(float, half_extents))}})

    def clear(self) -> None:
        """Remove the drawn boxes (labels stay; see remove_labels)."""
        remove_all(self.nodes)
        self.box_nodes.clear()

    def remove_labels(self) -> None:
        """Remove every c-keyframe's numbered label."""
        remove_all(list(self.labels.values()))
        self.labels.clear()
        self._label_at.clear()
