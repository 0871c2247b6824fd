"""Selecting a body with two left clicks, also when the viewer misses the double-click.

Studio's App selects on a Dear ImGui double-click (both presses within 0.3 s of viewer time and
6 px). Over a slow link or a software-rendered browser the two presses can arrive in one batch
or too far apart and are not seen as a double-click; then nothing can be dragged. This plugin
also accepts two left presses within `WINDOW_S` and `RADIUS_PX` outside any panel, and selects
the body under the cursor exactly as the App does (`ux.Pick`, `perturb.select`/`localpos`).
"""

from __future__ import annotations

import time

import numpy as np
from mujoco.studio import messages, plugin, ux
from mujoco.studio.dear_imgui import dear_imgui as imgui

WINDOW_S = 0.8
RADIUS_PX = 8.0


class ClickSelect(plugin.ViewerPlugin):
    def __init__(self) -> None:
        self._last: tuple[float, float, float] | None = None
        self.clicks = 0

    @messages.handler
    def on_update(self, _: messages.UpdateEvent) -> None:
        v = self.viewer
        io = imgui.GetIO()
        if v.model is None or v.data is None or io.WantCaptureMouse or io.KeyCtrl:
            return
        if not imgui.IsMouseClicked(imgui.MouseButton.Left):
            return
        self.clicks += 1
        now, x, y = time.monotonic(), io.MousePos.x, io.MousePos.y
        last, self._last = self._last, (now, x, y)
        if last is None or now - last[0] > WINDOW_S or np.hypot(x - last[1], y - last[2]) > RADIUS_PX:
            return
        self._last = None
        w, h = io.DisplaySize.x, io.DisplaySize.y
        if w <= 0 or h <= 0:
            return
        picked = ux.Pick(v.model, v.data, v.camera, x / w, y / h, w / h, v.vis_options)
        p = v.perturb
        if picked.body > 0:
            p.select, p.flexselect, p.skinselect = picked.body, picked.flex, picked.skin
            xmat = np.asarray(v.data.xmat[picked.body], float).reshape(3, 3)
            p.localpos = xmat.T @ (np.asarray(picked.point, float) - v.data.xpos[picked.body])
