"""The one error base of `study` (and of `analysis`, which sits on it): `StudyError`.

Each kind keeps the built-in base it had (`ValueError`, `RuntimeError`, `OSError`), so callers that
catch those still do. The CLI catches `StudyError` and `ckf.errors.CkfError` and prints the message
(exit 2; 1 when the error is also an `OSError`, a disk problem). Control-flow signals (the
simulated teacher's `_Stop`, the feedback's `_Superseded`, `session.signals.Stopped`) are not errors.
"""

from __future__ import annotations


class StudyError(Exception):
    """Base of every error `study` and `analysis` raise on purpose; its message names what to fix."""
