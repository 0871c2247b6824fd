"""The one error base of `ckf`: every error it raises on purpose is a `CkfError`.

A `CkfError`'s message names the file, the field and the fix, so a caller (the `study` CLI) prints it
and exits instead of showing a traceback. Each kind also keeps the built-in base it had before
(`ValueError`, `KeyError`, ...), so code that catches those still does. Control-flow signals that
never reach a user (`feedback_pool.Superseded`, `clearance.Unsupported`) are not errors and are not
`CkfError`s: one escaping to the CLI is a bug and should show its traceback.
"""

from __future__ import annotations


class CkfError(Exception):
    """Base of every error `ckf` raises on purpose; its message names what to fix."""
