"""Launch the teaching GUI: MuJoCo Studio's web viewer with the study's plugins.

- Binds 127.0.0.1 unless `host` says otherwise (Studio itself binds every interface, with no
  authentication): `LoopbackWebViewer` overrides the host Studio hard-codes.
- Studio keeps its settings in `~/.mujoco.ini`; `settings_ini()` points them at a file of ours
  (the session folder's `studio.ini`), whatever HOME is.
- `plugins(ctx)` is the full list: Studio's App (mouse picking and perturbation, camera) with
  its Options and Inspector panels hidden, our scene/stepping plugin, and the teaching panels.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from pathlib import Path
from typing import Iterator

from study.teach.bridge import TeachContext

DEFAULT_HOST = "127.0.0.1"


def plugins(ctx: TeachContext, *, studio_app: bool = True) -> list:
    from study.teach import (experimenter_panel, gui_editor, kgui, kinesthetic, overlay, picking, scene_plugin,
                             survey_panel)

    out: list = []
    if studio_app:
        from mujoco.studio import app as mjapp
        out.append(mjapp.App(mjapp.Config(show_options=False, show_inspector=False, show_status_bar=True)))
        out.append(picking.ClickSelect())
    out += [
        scene_plugin.TeachScene(ctx),
        kinesthetic.KinestheticSim(ctx), kinesthetic.KinestheticPanel(),
        gui_editor.GuiEditorSim(ctx), gui_editor.GuiEditorPanel(),
        kgui.KguiSim(ctx), kgui.KguiPanel(),
        experimenter_panel.ExperimenterSim(ctx), experimenter_panel.ExperimenterPanel(),
        survey_panel.SurveySim(ctx), survey_panel.SurveyPanel(),
        overlay.Overlay(),
    ]
    return out


def sim_plugins(ctx: TeachContext) -> list:
    from mujoco.studio import plugin
    return [p for p in plugins(ctx, studio_app=False) if isinstance(p, plugin.SimPlugin)]


@contextlib.contextmanager
def settings_ini(path: str | Path) -> Iterator[Path]:
    """Studio reads and writes its settings in `path` instead of ~/.mujoco.ini."""
    from mujoco.studio import ux

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    orig_load, orig_save, orig_reset = ux.load_settings, ux.save_settings, ux.reset_config

    def load_settings(ini_path: str = "", def_theme=None):
        kw = {} if def_theme is None else {"def_theme": def_theme}
        return orig_load(ini_path or str(path), **kw)

    def save_settings(theme, ini_path: str = ""):
        return orig_save(theme, ini_path or str(path))

    def reset_config(ini_path: str = ""):
        return orig_reset(ini_path or str(path))

    ux.load_settings, ux.save_settings, ux.reset_config = load_settings, save_settings, reset_config
    try:
        yield path
    finally:
        ux.load_settings, ux.save_settings, ux.reset_config = orig_load, orig_save, orig_reset


def _loopback_viewer_class(host: str):
    from mujoco.studio import web_viewer

    class LoopbackWebViewer(web_viewer.WebViewer):
        """Studio's WebViewer bound to `host` (it assigns '::' in __init__; the property ignores that)."""

        @property
        def _host(self) -> str:
            return host

        @_host.setter
        def _host(self, _value: str) -> None:
            pass

    return LoopbackWebViewer


def launch(ctx: TeachContext, *, host: str = DEFAULT_HOST, port: int = 0, title: str = "ckf-study"):
    """Start the web viewer in a daemon thread; returns the sim-side ViewerHandle.

    The caller runs `viewer_handle.run_sim_loop(handle)` (or its own `handle.sync()` loop) and
    closes the handle. The bound port is `viewer_port(handle)` once the viewer is up.
    """
    from mujoco.studio import launch_thread, messages, plugin, viewer_protocol

    if host not in ("127.0.0.1", "localhost", "::1"):
        warnings.warn(f"the teaching GUI listens on {host}: anyone who can reach port {port or 'auto'} there "
                      "can see and control the session (no authentication, no encryption)", stacklevel=2)
        print(f"WARNING: exposing the teaching GUI on {host} (no authentication).", file=sys.stderr)
    config = viewer_protocol.ViewerConfig(title=title, gfx="web", http_port=port)
    all_plugins = plugins(ctx)
    viewer_plugins, sim = plugin.split_plugins(all_plugins)
    viewer_cls = _loopback_viewer_class(host)
    port_box: dict = {}

    def target(endpoint) -> None:
        v = viewer_cls(config, endpoint, plugins=viewer_plugins)
        port_box["port"] = v.port
        viewer_protocol.run_viewer_loop(v)

    handle = launch_thread.launch_thread(target, sim_plugins=sim)
    handle._teach_port_box = port_box  # noqa: SLF001 - read by viewer_port
    handle.teach_plugins = all_plugins  # for in-process checks (tests)
    handle.dispatch(messages.LoadModelEvent(path=""))
    return handle


def viewer_port(handle, timeout: float = 20.0) -> int:
    import time
    t_end = time.monotonic() + timeout
    box = getattr(handle, "_teach_port_box", {})
    while "port" not in box:
        if time.monotonic() > t_end:
            raise TimeoutError("the web viewer did not start")
        time.sleep(0.02)
    return int(box["port"])
