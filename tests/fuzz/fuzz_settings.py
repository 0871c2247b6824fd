"""How many inputs each fuzzer draws: a few dozen in the normal suite (seconds), as many as
`CKF_FUZZ_INPUTS` says on demand:

    CKF_FUZZ_INPUTS=10000 python -m pytest -m fuzz tests/fuzz -q

Derandomised (the same inputs on every run for a given count), no example database, no deadline."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings


def inputs(default: int) -> int:
    try:
        return max(1, int(os.environ.get("CKF_FUZZ_INPUTS", default)))
    except ValueError:
        return default


def fuzz_settings(default: int) -> settings:
    return settings(derandomize=True, max_examples=inputs(default), deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))
