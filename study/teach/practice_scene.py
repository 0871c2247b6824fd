"""A practice scene drawn around the arm and the boxes: the obstacles of one training environment.

Live feedback (study.session.feedback) names the practice scenes where the skill fails; the page's
"Look at a failing scene" shows one of them here, on the shared scene, in the obstacles' own
colours, half transparent so the boxes inside stay visible, with the scene's name. `show(scene)`
takes `Environment.to_dict()` (ckf.environments: obstacles with kind box / cylinder / sphere,
MuJoCo half sizes in m, position, w-x-y-z quaternion, rgba); `hide()` removes it.
"""

from __future__ import annotations

from study.teach.handles import remove_all

ROOT = "/practice_scene"
OPACITY = 0.55


def _rgb(rgba) -> tuple[int, int, int]:
    return tuple(int(round(255 * float(c))) for c in (list(rgba) + [0.5, 0.5, 0.5])[:3])


class PracticeScene:
    """One practice scene's obstacles and name label on the shared scene (module docstring); `name` is
    the scene shown, None when hidden."""

    def __init__(self, scene_api):
        self.api = scene_api
        self.nodes: list = []
        self.name: str | None = None
        self._gen = 0

    def show(self, scene: dict) -> None:
        """Draw the scene's obstacles (replacing a scene shown before)."""
        self.hide()
        self._gen += 1
        name_shown = str(scene.get("name") or "")
        root = f"{ROOT}/s{self._gen}"
        for i, o in enumerate(scene.get("obstacles") or []):
            size = [float(s) for s in o.get("size") or []]
            kw = dict(position=tuple(float(x) for x in o.get("pos") or (0, 0, 0)),
                      wxyz=tuple(float(x) for x in o.get("quat") or (1, 0, 0, 0)),
                      color=_rgb(o.get("rgba") or (0.75, 0.2, 0.6, 1.0)), opacity=OPACITY,
                      cast_shadow=False, receive_shadow=False)
            kind, name = o.get("kind"), f"{root}/o{i}"
            if kind == "box" and len(size) >= 3:
                node = self.api.add_box(name, dimensions=tuple(2 * s for s in size[:3]), **kw)
            elif kind == "cylinder" and len(size) >= 2:
                node = self.api.add_cylinder(name, radius=size[0], height=2 * size[1], **kw)
            elif kind == "sphere" and size:
                node = self.api.add_icosphere(name, radius=size[0], **kw)
            else:
                continue
            self.nodes.append(node)
        top = max((float((o.get("pos") or [0, 0, 0])[2]) + float((o.get("size") or [0])[-1])
                   for o in scene.get("obstacles") or []), default=0.3)
        self.nodes.append(self.api.add_label(f"{root}/label", f"practice scene {name_shown}",
                                             position=(0.45, 0.0, top + 0.12)))
        self.name = name_shown  # last: a reader that sees the name sees the whole scene drawn

    def hide(self) -> None:
        """Remove the shown scene's obstacles and label."""
        remove_all(self.nodes)
        self.name = None
