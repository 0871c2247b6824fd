"""Teaching in the browser: MuJoCo Studio plugins for the kinesthetic, GUI and K-GUI modes.

One job per module:
- `app`: launch the web viewer (loopback by default) with the plugins; HOME-independent settings.
- `scene`: the teaching model (task scene + drag handle + c-keyframe slots).
- `scene_plugin`: loads that model into Studio and steps it (compliant arm, held arm, preview).
- `kinesthetic`: New / Record / Hand / End / Discard demonstration, on the sim and viewer side.
- `gui_editor`: c-keyframe boxes: select, drag, numeric entry, Create / Delete / reorder, Preview.
- `overlay`: draws boxes, orientation arrows and recorded keyframe markers as extra geoms.
- `kgui`: after the demonstrations, the learned skill opens in the GUI editor.
- `experimenter_panel`, `survey_panel`: the session's status, controls and questionnaires.
- `bridge`: the only way the plugins reach the session: actions in, state out.
- `runner_session`: the session: `study.runner.Runner` behind the calls the plugins make.
- `preview`: a runner plan as an arm animation.
- `messages`: the Studio messages between the viewer and the sim thread.

The front end holds no state of its own: every action goes to the runner (`bridge`,
`runner_session`), which logs it, and the panels draw what the runner's view says.
"""
