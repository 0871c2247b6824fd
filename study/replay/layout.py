"""The recording's layout and stream: the default Rerun blueprint, timelines, a reproducible stream."""

from __future__ import annotations

import datetime as _dt

APPLICATION_ID = "ckf-study"
SESSION_TIMELINE = "session"
WALL_TIMELINE = "wall_clock"
# the default camera: the table and the arm from the front right, not the whole 6 m floor
EYE_POSITION = (1.25, -0.95, 0.8)
EYE_TARGET = (0.35, -0.03, 0.12)


def blueprint(teaching_limit_s: float | None = None, feedback: bool = False):
    """The default layout: the 3D scene, the status and timer beside it, the event log below; the
    timer's scale is the recorded protocol's teaching limit. With live feedback in the log, a plot
    of the training score (and the scenes that plan) and the failing scenes' names beside it."""
    import rerun as rr
    import rerun.blueprint as rrb

    side = [rrb.TextDocumentView(name="status", origin="/status"), None,
            rrb.TextDocumentView(name="log report", origin="/replay")]
    shares = [3, 3, 2]
    if feedback:
        side += [rrb.TimeSeriesView(name="training score (practice scenes)", origin="/feedback",
                                    contents=["/feedback/training_score", "/feedback/planned"]),
                 rrb.TextLogView(name="failing practice scenes", origin="/feedback/failing_scenes")]
        shares += [3, 2]

    side[1] = rrb.TimeSeriesView(
        name="time left (s)", origin="/timer/remaining_s",
        # the protocol's whole limit and the last 5 minutes, wherever the cursor is
        axis_y=rrb.ScalarAxis(range=(0.0, teaching_limit_s) if teaching_limit_s else None),
        axis_x=rrb.TimeAxis(view_range=rr.TimeRange(
            start=rr.TimeRangeBoundary.cursor_relative(seconds=-300.0),
            end=rr.TimeRangeBoundary.cursor_relative(seconds=30.0))))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial3DView(name="scene", origin="/world", eye_controls=rrb.EyeControls3D(
                    position=EYE_POSITION, look_target=EYE_TARGET, eye_up=(0.0, 0.0, 1.0))),
                rrb.Vertical(*side, row_shares=shares),
                column_shares=[3, 1]),
            rrb.TextLogView(name="events", origin="/events"),
            row_shares=[3, 1]),
        rrb.TimePanel(timeline=SESSION_TIMELINE),
        collapse_panels=False)


def make_recording(recording_id: str):
    """A stream whose bytes depend only on what is logged (fixed id, no log time/tick, size-only flushes)."""
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False,
                             batcher_config=rr.ChunkBatcherConfig(flush_tick=_dt.timedelta(hours=24),
                                                                  flush_num_bytes=1 << 20, flush_num_rows=4096))
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec
