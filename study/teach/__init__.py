"""The participant's page in the browser, built on viser (the MuJoCo Studio plugins are retired).

One job per module:
- `app`: `Frontend`, the two servers (participant, experimenter) and the loop that keeps them in
  step with the runner (`study.runner.Runner`, C1: events in, `view()` and notices out);
- `security`: loopback by default, the port checked before anything is written, Host/Origin
  and token filter, no share tunnels;
- `world`: the task's scene and the Jaco from the MuJoCo model's meshes, posed by forward kinematics;
- `world_view`: the task's physical objects (cup, balls, lid) drawn where the physics has them;
- `preview_motion`: a preview's executed arm and objects played, then what happened in words;
- `boxes`: the skill's c-keyframe boxes and the recorded keyframes;
- `kinesthetic`: the hand gizmo and IK (K, K-GUI);
- `editor`: the selected box's gizmo and face handles (G, K-GUI's editor);
- `page`: the participant's controls; `experimenter`: the experimenter's; `surveys`: the forms;
- `reasons`: a failed preview's reason code as a sentence and a hint;
- `geometry`: rotations, roll/pitch/yaw and face drags.
"""
