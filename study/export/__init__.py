"""Exports of a session log to other tools' formats (docs/foxglove.md)."""

from study.export.errors import ExportError

__all__ = ["ExportError"]
