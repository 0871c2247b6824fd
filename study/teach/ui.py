"""Small Dear ImGui helpers shared by the panels (fixed places, so tests can click them)."""

from __future__ import annotations

from mujoco.studio.dear_imgui import dear_imgui as imgui

BUTTON_H = 26.0
#: Screen rectangles (x0, y0, x1, y1) of the widgets drawn in the last frames, by id: lets
#: tests and scripted checks click the real widgets instead of guessing coordinates.
RECTS: dict[str, tuple[float, float, float, float]] = {}
#: [mouse x, mouse y, display width, display height] as the viewer saw them in the last frame
MOUSE: list[float] = [0.0, 0.0, 0.0, 0.0]
#: [frames built, left double-clicks seen, frames where ImGui wanted the mouse]
FRAMES: list[int] = [0, 0, 0]


def remember(wid: str) -> None:
    a, b = imgui.GetItemRectMin(), imgui.GetItemRectMax()
    RECTS[wid] = (a.x, a.y, b.x, b.y)


def window_flags() -> int:
    f = imgui.WindowFlags
    return int(f.NoMove) | int(f.NoResize) | int(f.NoCollapse) | int(f.NoSavedSettings) | int(f.NoDocking)


def begin(title: str, wid: str, x: float, y: float, w: float, h: float) -> bool:
    """A panel at a fixed place; call `imgui.End()` whatever this returns."""
    imgui.SetNextWindowPos(imgui.Vec2(x, y), imgui.Cond.Always)
    imgui.SetNextWindowSize(imgui.Vec2(w, h), imgui.Cond.Always)
    expanded, _ = imgui.Begin(f"{title}###{wid}", None, window_flags())
    return expanded


def button(label: str, wid: str, width: float = 0.0, enabled: bool = True) -> bool:
    if not enabled:
        imgui.BeginDisabled(True)
    pressed = imgui.Button(f"{label}###{wid}", imgui.Vec2(width, BUTTON_H))
    remember(wid)
    if not enabled:
        imgui.EndDisabled()
    return pressed and enabled


def fmt_time(seconds: float) -> str:
    s = max(0, int(round(seconds)))
    return f"{s // 60:d}:{s % 60:02d}"


RED = (0.9, 0.25, 0.2, 1.0)
GREEN = (0.25, 0.75, 0.3, 1.0)
AMBER = (0.95, 0.65, 0.1, 1.0)


def colored(rgba, text: str) -> None:
    imgui.TextColored(imgui.Vec4(*rgba), text)
