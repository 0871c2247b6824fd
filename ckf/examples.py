"""Example keyframe demonstrations: the ones `study demo` learns from, and how they were made.

`ckf/data/demonstrations/<task>.json` holds four demonstrations per task, made once by
`python -m ckf.examples` from the task's natural keyframes (each keyframe drawn inside its
region, with a little orientation noise, as a careful teacher would give them). They are data:
loading them never re-rolls them.
"""

from __future__ import annotations

import json
import sys
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ckf.tasks import get_task, task_names

DATA = Path(str(resources.files("ckf"))) / "data" / "demonstrations"


def make_demonstrations(task: str, n: int = 4, seed: int = 0) -> list[list[dict]]:
    """n demonstrations of `task`: every natural keyframe, placed at random inside its spread."""
    spec = get_task(task)
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n):
        demo = []
        for nk in spec.natural_keyframes:
            pos = np.asarray(nk.position) + rng.uniform(-0.9, 0.9, 3) * np.asarray(nk.spread)
            tilt = Rotation.from_rotvec(rng.normal(0.0, 0.03, 3))
            q = (tilt * Rotation.from_quat(nk.orientation, scalar_first=True)).as_quat(scalar_first=True)
            demo.append({"position": [round(float(x), 5) for x in pos],
                         "orientation": [round(float(x), 6) for x in q], "hand": nk.hand})
        demos.append(demo)
    return demos


def load_demonstrations(task: str = "platter") -> list[list[dict]]:
    """The stored example demonstrations of a task (a list of lists of keyframe dicts)."""
    path = DATA / f"{task}.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no example demonstrations for task {task!r}; "
                                f"run `python -m ckf.examples` to make them")
    return json.loads(path.read_text())["demonstrations"]


def main(argv: list[str]) -> int:
    """`python -m ckf.examples [--force]`: write each task's example demonstrations (seeded by the task's
    index); existing files are kept unless --force."""
    force = "--force" in argv
    DATA.mkdir(parents=True, exist_ok=True)
    for i, task in enumerate(task_names()):
        path = DATA / f"{task}.json"
        if path.exists() and not force:
            print(f"{path} exists; pass --force to remake it")
            continue
        body = {"task": task, "made_by": "python -m ckf.examples", "seed": i,
                "demonstrations": make_demonstrations(task, seed=i)}
        path.write_text(json.dumps(body, indent=1) + "\n")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
