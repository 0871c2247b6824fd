"""Kinesthetic teaching (K): the participant moves the arm and records keyframes; the skill is
learned from the completed demonstrations, again when teaching ends. No editor."""

from __future__ import annotations

from study.session.modes.base import TeachingMode


class Kinesthetic(TeachingMode):
    """Demonstrations only (Kurenkov et al. 2015's K condition)."""

    name, label = "kinesthetic", "kinesthetic"
    demonstrates = True
    simulated_comments = ("Kinesthetic seems more intuitive.", "Moving the arm is easy to learn.",
                          "Kinesthetic shows me exactly what is required, but it is hard to be precise.")


MODE = Kinesthetic()
