"""The participant page's frame rate against a plain three.js page of the same scene (issue 22).

    python benchmarks/frontend_three.py [--rounds 5] [--seconds 3]

Issue 22 asks that every phase of the page keep >= 0.8 of the frame rate of a plain three.js page
in the same browser. The plain page here is built from the very draw calls the page makes: the
task's world (`study.teach.world.World`) and its objects (`study.teach.world_view.TaskObjects`)
are drawn once onto a recording stand-in for viser's scene API, and that recording (meshes,
boxes, cylinders, spheres, the floor grid, the batched balls, every node's pose) is rebuilt with
three.js 0.186.0 (viser 1.1's own version; `vendor/`, made by `vendor/README.md`'s command) with
the same lights (viser's two default directional lights, no environment map), the same camera
(read from the page's client), the same canvas size and the same pixel ratio (the page's
`RENDER_SCALE`), and the arm's links moved every frame along a joint sweep. It has none of
viser's React panel, gizmos or labels: the ratio is what the framework and our page's own parts
cost on top of drawing the scene.

Measured in one headless Debian chromium (1280x800, SwiftShader), both tabs open, the tab not being
measured frozen (CDP `Page.setWebLifecycleState`), rounds interleaved so load drifts hit both:
- `idle`: K teaching, nothing moves: viser then draws nothing (it draws on demand), so its
  animation ticks per second (how often it could draw) stand against the plain page's frames;
- `hand drag`: the hand's gizmo dragged out and back (the arm follows every pointer move);
- `preview`: a preview's animation of a planned skill.
Frame rates count frames drawn (an animation tick in which a WebGL draw call ran), the same
counter injected in both tabs. Medians over rounds, with the machine's load average. The machine is 2 shared cores.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE.parent))

THREE_JS = HERE / "vendor" / "three-0.186.0-subset.min.js"
PLAIN_URL = "http://plain.invalid/"
TARGET = 0.8
#: frames the page actually drew (a requestAnimationFrame tick in which some WebGL draw call ran):
#: viser draws on demand, so its bare tick count says nothing while nothing moves
DRAWN_COUNTER = """window.__frames = 0; window.__drawn = 0; (function () {
  let drew = false;
  for (const C of [window.WebGLRenderingContext, window.WebGL2RenderingContext]) {
    if (!C) continue;
    for (const f of ['drawElements', 'drawArrays', 'drawElementsInstanced', 'drawArraysInstanced']) {
      const o = C.prototype[f]; if (!o) continue;
      C.prototype[f] = function (...a) { drew = true; return o.apply(this, a); };
    }
  }
  (function tick() { window.__frames++; if (drew) { window.__drawn++; drew = false; } requestAnimationFrame(tick); })();
})();"""


class _Node:
    """A recorded scene node: its kind, its parameters and its (settable) pose."""

    def __init__(self, kind: str, name: str, kw: dict):
        self.kind, self.name = kind, name
        self.position = tuple(kw.pop("position", (0.0, 0.0, 0.0)))
        self.wxyz = tuple(kw.pop("wxyz", (1.0, 0.0, 0.0, 0.0)))
        self.kw = kw
        self.visible = True

    def remove(self) -> None:
        self.visible = False


class SceneRecorder:
    """Stands in for viser's scene API: keeps every node the page's world code adds."""

    def __init__(self):
        self.nodes: dict[str, _Node] = {}

    def _add(self, kind: str, name: str, kw: dict) -> _Node:
        self.nodes[name] = n = _Node(kind, name, dict(kw))
        return n

    def add_frame(self, name, **kw):
        return self._add("frame", name, kw)

    def add_mesh_simple(self, name, vertices, faces, **kw):
        return self._add("mesh", name, {**kw, "vertices": np.asarray(vertices, np.float32),
                                        "faces": np.asarray(faces, np.uint32)})

    def add_box(self, name, **kw):
        return self._add("box", name, kw)

    def add_cylinder(self, name, **kw):
        return self._add("cylinder", name, kw)

    def add_icosphere(self, name, **kw):
        return self._add("icosphere", name, kw)

    def add_grid(self, name, **kw):
        return self._add("grid", name, kw)

    def add_batched_meshes_simple(self, name, vertices, faces, **kw):
        return self._add("batched", name, {**kw, "vertices": np.asarray(vertices, np.float32),
                                           "faces": np.asarray(faces, np.uint32)})


def _color(c) -> list[float]:
    c = (200, 200, 200) if c is None else c
    return [float(x) / 255.0 for x in c[:3]]


def record_scene(task: str, n_poses: int = 120) -> dict:
    """The page's scene for `task` as JSON-ready data: nodes and a sweep of the arm links' poses."""
    from study.teach.world import ARM_ROOT, World
    from study.teach.world_view import TaskObjects

    rec = SceneRecorder()
    objects = TaskObjects(rec)
    world = World(rec, task, hide=objects.set_task(task))
    nodes = []
    for n in rec.nodes.values():
        if not n.visible:
            continue
        kw = n.kw
        d = {"kind": n.kind, "name": n.name, "position": list(map(float, n.position)),
             "wxyz": list(map(float, n.wxyz)), "color": _color(kw.get("color") or kw.get("batched_colors")),
             "opacity": float(kw.get("opacity", 1.0))}
        if n.kind in ("mesh", "batched"):
            d["vertices"] = kw["vertices"].ravel().tolist()
            d["faces"] = kw["faces"].ravel().tolist()
        if n.kind == "batched":
            d["positions"] = np.asarray(kw["batched_positions"], float).tolist()
            d["wxyzs"] = np.asarray(kw["batched_wxyzs"], float).tolist()
        for key in ("dimensions", "radius", "height", "width", "cell_size", "wireframe"):
            if key in kw:
                d[key] = kw[key] if not isinstance(kw[key], tuple) else list(map(float, kw[key]))
        nodes.append(d)
    # a sweep of the arm as a drag moves it: every joint a little, there and back
    home = world.home.copy()
    frames = [f"{ARM_ROOT}/b{b}" for b in world.arm_bodies]
    poses = []
    for i in range(n_poses):
        q = home + 0.25 * np.sin(2 * np.pi * i / n_poses) * np.linspace(1.0, 0.3, len(home))
        world.pose(q, "open")
        poses.append([[*map(float, rec.nodes[f].position), *map(float, rec.nodes[f].wxyz)] for f in frames])
    return {"nodes": nodes, "arm_frames": frames, "arm_poses": poses}


PLAIN_HTML = """<!doctype html><html><head><meta charset="utf-8"><style>html,body{margin:0;overflow:hidden;
background:#fff}</style></head><body><script type="module">
import * as T from './three.js';
const S = await (await fetch('./scene.json')).json();
const renderer = new T.WebGLRenderer({antialias: true});
renderer.setPixelRatio(S.pixel_ratio); renderer.setSize(S.width, S.height);
renderer.outputColorSpace = T.SRGBColorSpace; renderer.toneMapping = T.ACESFilmicToneMapping;
document.body.appendChild(renderer.domElement);
const scene = new T.Scene(); scene.background = new T.Color(1, 1, 1);
const key = new T.DirectionalLight(0xffffff, 3.0); key.position.set(-0.2, -0.2, 1.0); scene.add(key);
const fill = new T.DirectionalLight(0xffffff, 0.4); fill.position.set(0, 0, -1); scene.add(fill);
const cam = new T.PerspectiveCamera(S.camera.fov_deg, S.width / S.height, 0.01, 100);
cam.up.set(0, 0, 1); cam.position.fromArray(S.camera.position); cam.lookAt(...S.camera.look_at);
const byName = {'': scene};
const parentOf = n => { const i = n.lastIndexOf('/'); return i <= 0 ? '' : n.slice(0, i); };
const mat = n => new T.MeshStandardMaterial({color: new T.Color(...n.color), opacity: n.opacity,
  transparent: n.opacity < 0.999, wireframe: !!n.wireframe});
function geometry(n) {
  const g = new T.BufferGeometry();
  g.setAttribute('position', new T.BufferAttribute(new Float32Array(n.vertices), 3));
  g.setIndex(new T.BufferAttribute(new Uint32Array(n.faces), 1)); g.computeVertexNormals(); return g;
}
for (const n of S.nodes) {
  let o;
  if (n.kind === 'frame') o = new T.Group();
  else if (n.kind === 'mesh') o = new T.Mesh(geometry(n), mat(n));
  else if (n.kind === 'box') o = new T.Mesh(new T.BoxGeometry(...n.dimensions), mat(n));
  else if (n.kind === 'cylinder') { const g = new T.CylinderGeometry(n.radius, n.radius, n.height, 32);
    g.rotateX(Math.PI / 2); o = new T.Mesh(g, mat(n)); }
  else if (n.kind === 'icosphere') o = new T.Mesh(new T.IcosahedronGeometry(n.radius, 2), mat(n));
  else if (n.kind === 'grid') { o = new T.GridHelper(n.width, Math.round(n.width / n.cell_size), 0x999999, 0xcccccc);
    o.rotation.x = Math.PI / 2; }
  else if (n.kind === 'batched') {
    o = new T.InstancedMesh(geometry(n), mat(n), n.positions.length); const m = new T.Matrix4();
    n.positions.forEach((p, i) => { const w = n.wxyzs[i];
      m.compose(new T.Vector3(...p), new T.Quaternion(w[1], w[2], w[3], w[0]), new T.Vector3(1, 1, 1));
      o.setMatrixAt(i, m); });
  } else continue;
  if (n.kind !== 'grid') { o.position.fromArray(n.position); const w = n.wxyz; o.quaternion.set(w[1], w[2], w[3], w[0]); }
  else o.position.fromArray(n.position);
  (byName[parentOf(n.name)] || scene).add(o); byName[n.name] = o;
}
const arm = S.arm_frames.map(f => byName[f]);
let i = 0;
(function frame() {
  const p = S.arm_poses[i++ % S.arm_poses.length];
  arm.forEach((o, k) => { const v = p[k]; o.position.set(v[0], v[1], v[2]); o.quaternion.set(v[4], v[5], v[6], v[3]); });
  renderer.render(scene, cam); requestAnimationFrame(frame);
})();
window.__ready = true;
</script></body></html>"""


def _fps(page, seconds: float, counter: str = "__drawn") -> float:
    """Frames drawn (or, with counter="__frames", animation ticks) per second over `seconds`."""
    f0, t0 = page.evaluate(f"window.{counter}"), time.perf_counter()
    page.wait_for_timeout(int(1000 * seconds))
    return (page.evaluate(f"window.{counter}") - f0) / (time.perf_counter() - t0)


def _state(cdp, state: str) -> None:
    cdp.send("Page.setWebLifecycleState", {"state": state})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=3.0, help="length of each idle measurement window")
    args = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright

    from browser_util import Live, button, edit_one_reachable_box, launch, open_tab, project, wait_for
    from study import runner as R
    from study.teach import geometry
    from study.teach.app import RENDER_SCALE

    tmp = Path(tempfile.mkdtemp(prefix="bench-three-"))
    os.environ["HOME"] = str(tmp / "home")
    runner = R.Runner(None, "B4", root=tmp / "sessions", order=["KG", "G", "K"])
    runner.handle(R.Next())  # practice, K-GUI: a demonstration first
    live = Live(runner)
    fe = live.fe
    scene = record_scene(runner.view()["task"])
    out: dict[str, dict[str, list[float]]] = {}
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp / "profile")
            page = open_tab(ctx, live.url, "New demonstration", init=(DRAWN_COUNTER,), settle_ms=1500)
            cam = live.client().camera
            canvas = page.evaluate("Array.from(document.querySelectorAll('canvas')).map(c => "
                                   "[c.clientWidth, c.clientHeight]).sort((a, b) => b[0] * b[1] - a[0] * a[1])[0]")
            scene.update(width=canvas[0], height=canvas[1], pixel_ratio=RENDER_SCALE,
                         camera={"position": list(map(float, cam.position)), "look_at": list(map(float, cam.look_at)),
                                 "fov_deg": float(np.degrees(cam.fov))})
            files = {"": ("text/html", PLAIN_HTML.encode()), "three.js": ("text/javascript", THREE_JS.read_bytes()),
                     "scene.json": ("application/json", json.dumps(scene).encode())}
            plain = ctx.new_page()
            plain.add_init_script(DRAWN_COUNTER)
            plain.route(PLAIN_URL + "**", lambda route: route.fulfill(
                content_type=files[route.request.url[len(PLAIN_URL):]][0],
                body=files[route.request.url[len(PLAIN_URL):]][1]))
            plain.goto(PLAIN_URL)
            wait_for(lambda: plain.evaluate("window.__ready === true"), 60, "the plain three.js page", plain)
            cdp_page, cdp_plain = ctx.new_cdp_session(page), ctx.new_cdp_session(plain)

            def measure(phase: str, viser_fps) -> None:
                _state(cdp_plain, "frozen")
                page.bring_to_front()
                v = viser_fps()
                _state(cdp_plain, "active")
                _state(cdp_page, "frozen")
                plain.bring_to_front()
                p = _fps(plain, args.seconds)
                _state(cdp_page, "active")
                page.bring_to_front()
                rec = out.setdefault(phase, {"viser": [], "plain": []})
                rec["viser"].append(v)
                rec["plain"].append(p)
                print(f"{phase:10s} viser {v:5.1f}  plain three.js {p:5.1f} frames/s  ratio {v / p:4.2f}  "
                      f"load {os.getloadavg()[0]:.1f}", flush=True)

            def hand_drag() -> float:
                w = fe.world
                pos, quat = w.fk(w.qpos)
                m = geometry.matrix(quat)
                a, tip = project(cam, pos), project(cam, pos + 0.75 * 0.22 * m[:, 0])
                d = np.subtract(tip, a) / np.linalg.norm(np.subtract(tip, a))
                page.mouse.move(*tip)
                page.wait_for_timeout(200)
                page.mouse.down()
                f0, t0 = page.evaluate("window.__drawn"), time.perf_counter()
                for i in range(1, 41):  # out and back, twice
                    s = 3 * (i % 20 if i % 20 <= 10 else 20 - i % 20)
                    page.mouse.move(tip[0] + s * d[0], tip[1] + s * d[1])
                    page.wait_for_timeout(30)
                fps = (page.evaluate("window.__drawn") - f0) / (time.perf_counter() - t0)
                page.mouse.up()
                page.wait_for_timeout(300)
                return fps

            for _ in range(args.rounds):
                # idle: viser draws nothing while nothing moves, so its animation ticks (how often it could
                # draw) stand against the plain page's drawn frames
                measure("idle", lambda: _fps(page, args.seconds, "__frames"))
                measure("hand drag", hand_drag)
            # the editor with one box where the practice task plans, then previews
            button(page, "New demonstration").click()
            wait_for(lambda: runner.view()["current_demonstration"] is not None, 30, "the demonstration", page)
            button(page, "Record keyframe").click()
            button(page, "End demonstration").click()
            wait_for(lambda: runner.view()["demonstrations"] == 1, 30, "the demonstration's end", page)
            edit_one_reachable_box(page, fe, runner)

            def preview() -> float:
                wait_for(lambda: not fe.animating and not runner.view()["preview_pending"], 60, "idle", page)
                button(page, "Preview").click()
                wait_for(lambda: fe.animating, 60, "the preview's motion", page)
                f0, t0 = page.evaluate("window.__drawn"), time.perf_counter()
                while fe.animating and time.perf_counter() - t0 < 20:
                    page.wait_for_timeout(100)
                return (page.evaluate("window.__drawn") - f0) / (time.perf_counter() - t0)

            for _ in range(args.rounds):
                measure("preview", preview)
            ctx.close()
    finally:
        live.close()
    print(f"\nmedians over {args.rounds} rounds (canvas {canvas[0]}x{canvas[1]} CSS px at pixel ratio "
          f"{RENDER_SCALE}; target >= {TARGET} of the plain page):")
    worst = None
    for phase, r in out.items():
        ratio = float(np.median(np.divide(r["viser"], r["plain"])))
        worst = ratio if worst is None else min(worst, ratio)
        print(f"  {phase:10s} page {np.median(r['viser']):5.1f}  plain {np.median(r['plain']):5.1f} frames/s  "
              f"ratio {ratio:4.2f}  {'met' if ratio >= TARGET else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
