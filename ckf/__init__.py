"""ckf: constrained-keyframe (c-keyframe) skills, usable without the study platform.

`ckf.skill` holds the model, `ckf.learn` learns it from keyframe demonstrations; the robot,
scenes, planning and robustness modules execute and test it on a simulated Kinova Jaco.
"""

from ckf.skill import CKeyframe, Provenance, Skill, SkillFormatError

__all__ = ["CKeyframe", "Provenance", "Skill", "SkillFormatError"]
