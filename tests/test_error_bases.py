"""Every error a package raises on purpose derives from its one base, so the CLI catches the base."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import ckf
import study
from ckf.errors import CkfError
from study.errors import StudyError

#: Exceptions that are control flow or caught where they arise (a feedback worker that stopped), never
#: shown to a user: not errors of the package, so not under its base.
SIGNALS = {"ckf.feedback_pool.Superseded", "ckf.feedback_pool.PoolBroken", "ckf.clearance.Unsupported",
           "study.simulated._Stop", "study.session.feedback._Superseded", "study.session.signals.Stopped"}


def _exception_classes(package):
    for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and not issubclass(obj, Warning) \
                    and obj.__module__ == info.name:
                yield f"{info.name}.{name}", obj


def test_every_error_of_ckf_is_a_ckf_error():
    found = dict(_exception_classes(ckf))
    assert "ckf.skill_format.SkillFormatError" in found
    stray = [n for n, c in found.items() if n not in SIGNALS and not issubclass(c, CkfError)]
    assert stray == []


def test_every_error_of_study_and_analysis_is_a_study_error():
    import analysis

    found = dict(_exception_classes(study)) | dict(_exception_classes(analysis))
    assert "study.protocol_model.ProtocolError" in found and "analysis.tidy_data.AnalysisInputError" in found
    stray = [n for n, c in found.items() if n not in SIGNALS and not issubclass(c, StudyError)]
    assert stray == []


def test_the_built_in_bases_are_kept_for_callers_that_catch_them():
    from ckf.skill import SkillFormatError
    from ckf.tasks import UnknownTaskError
    from study.log.errors import LogWriteError
    from study.protocol import ProtocolError

    assert issubclass(SkillFormatError, ValueError) and issubclass(UnknownTaskError, KeyError)
    assert issubclass(ProtocolError, ValueError) and issubclass(LogWriteError, OSError)
