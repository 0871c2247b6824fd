"""The platform and the library versions that make a result: `study --version`, stats.json.

Read from the installed distributions' metadata (importlib.metadata), so nothing heavy is
imported: `study --version` stays instant. A library that is not installed reads
"not installed".
"""

from __future__ import annotations

import platform
import sys

#: the libraries whose versions decide a result (simulation, planning, statistics, logs, replay)
LIBRARIES = ("mujoco", "dm-control", "ompl", "numpy", "scipy", "scikit-learn", "pandas",
             "statsmodels", "pingouin", "matplotlib", "mcap", "rerun-sdk", "foxglove-sdk", "viser",
             "dask")


def own_version() -> str:
    """The installed ckf-study version (the source tree's pyproject version when not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _v

    try:
        return _v("ckf-study")
    except PackageNotFoundError:
        import tomllib
        from pathlib import Path

        try:
            with open(Path(__file__).resolve().parents[1] / "pyproject.toml", "rb") as f:
                return str(tomllib.load(f)["project"]["version"])
        except (OSError, KeyError, ValueError):
            return "unknown"


def versions() -> dict[str, str]:
    """{'ckf-study': ..., 'python': ..., 'platform': ..., '<library>': ...}."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"ckf-study": own_version(), "python": platform.python_version(),
           "implementation": sys.implementation.name, "platform": platform.platform(),
           "machine": platform.machine()}
    for lib in LIBRARIES:
        try:
            out[lib] = version(lib)
        except PackageNotFoundError:
            out[lib] = "not installed"
    return out


def version_text() -> str:
    """`study --version`'s text: ckf-study's version, Python and the OS on one line, then each library's."""
    v = versions()
    head = (f"study {v['ckf-study']} (ckf-study) on Python {v['python']} ({v['implementation']}), "
            f"{v['platform']}")
    return head + "\n" + "\n".join(f"  {lib} {v[lib]}" for lib in LIBRARIES)
