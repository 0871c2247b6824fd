"""The study design the analysis adapts to: conditions, tasks, limits, instruments, plan, profile.

Everything the analysis needs to know about a study comes from here, and a `Design` comes from
the protocol the sessions recorded (`Design.from_protocol`), or, for a CSV, from the CSV's own
contents (`Design.from_table`) or a protocol named with `--protocol`. Nothing about the paper is
a constant of the analysis: the paper's presentation (its Table I/II column order and task
names) is the `kurenkov2015` profile, chosen because the protocol is the paper's.

A `Measure` says what one column of the tidy table is: its label, kind (time, Likert item,
score, count out of a total) and scale (the Likert range and its anchors, the time limit), so
tests, figures and tables treat every instrument alike.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any, Iterable, Sequence

from study.analysis_plan import AnalysisPlan

#: NASA-TLX subscales (question id tlx_<key>), in the instrument's order
TLX_SUBSCALES = ("mental", "physical", "temporal", "performance", "effort", "frustration")


@dataclasses.dataclass(frozen=True)
class ConditionInfo:
    """One condition as the analysis names it: id (as logged), display name, teaching mode, learn method."""

    id: str
    name: str
    mode: str = ""
    learn_method: str = ""  # the recorded protocol's learn_method ("" when the design has no protocol)


@dataclasses.dataclass(frozen=True)
class Measure:
    """One analysable column of the tidy table."""

    key: str                       # column name
    label: str                     # axis / heading text
    kind: str                      # "time" | "likert" | "score" | "count"
    low: float | None = None       # scale ends (Likert / score), None when open
    high: float | None = None
    anchors: tuple[str, str] = ("", "")
    instrument: str = ""
    total_key: str | None = None   # for counts: the column holding "out of"

    @property
    def ordinal(self) -> bool:
        """The measure is a Likert item (ordered categories), not a time, score or count."""
        return self.kind == "likert"


@dataclasses.dataclass(frozen=True)
class Profile:
    """How results are presented: column order, condition and task names, table titles."""

    name: str
    condition_order: tuple[str, ...] = ()      # empty: the protocol's order
    task_names: dict = dataclasses.field(default_factory=dict)
    table1_title: str = "Table I: successes per participant and condition"
    table2_title: str = "Table II: success percentage by task and condition"


PAPER_PROFILE = Profile(
    "kurenkov2015", ("G", "K", "KG"), {"platter": "Platter", "pour": "Pour", "box": "Close Box Lid"},
    "Table I: constraint robustness per participant and mode (skills taught platter-pour-box)",
    "Table II: constraint robustness by skill type")
PROFILES = {"kurenkov2015": PAPER_PROFILE}


@dataclasses.dataclass(frozen=True)
class Design:
    """Everything the analysis knows about a study: conditions, tasks, the teaching limit and warning (s),
    the instruments, the analysis plan, the presentation profile and any between-subjects factor.
    Built by `from_protocol` or `from_table`, never from constants."""

    conditions: tuple[ConditionInfo, ...]
    tasks: tuple[str, ...]
    teaching_limit_s: float | None = None
    warning_s: float | None = None
    instruments_after: tuple[str, ...] = ("difficulty",)
    instruments_final: tuple[str, ...] = ("preference", "comments")
    plan: AnalysisPlan | None = None
    profile: Profile = Profile("generic")
    between: str | None = None
    #: the between-subjects factor's levels as the protocol declares them, (id, name), in its order
    between_levels: tuple[tuple[str, str], ...] = ()
    #: the conditions each level's participants get, (level id, condition ids), when the protocol
    #: gives levels their own conditions (`[[between.levels]] conditions`); () when all get all
    level_conditions: tuple[tuple[str, tuple[str, ...]], ...] = ()
    name: str = ""
    source: str = ""              # where the design came from, in words (for the report)
    sha256: str = ""
    protocol: dict | None = None  # the protocol (as parsed) it came from, for design.json
    #: the protocol's surveys.before (e.g. demographics) and its own instruments ([[instruments]], by id)
    instruments_before: tuple[str, ...] = ()
    own_instruments: dict = dataclasses.field(default_factory=dict)
    #: how tasks meet conditions (study.protocol.TASK_ASSIGNMENTS); crossed and latin make task a
    #: factor of its own (analysis.condition_task)
    task_assignment: str = "by_position"

    # -- names ---------------------------------------------------------------------------------
    @property
    def ids(self) -> tuple[str, ...]:
        """The condition ids, in the protocol's order."""
        return tuple(c.id for c in self.conditions)

    @property
    def k(self) -> int:
        """How many conditions the design has."""
        return len(self.conditions)

    @property
    def display_order(self) -> tuple[str, ...]:
        """Condition ids in the order tables and figures show them (the profile's, else the protocol's)."""
        order = [c for c in self.profile.condition_order if c in self.ids]
        return tuple(order + [c for c in self.ids if c not in order])

    def cname(self, cid: str) -> str:
        """The display name of condition `cid` (the id itself when unknown)."""
        return next((c.name for c in self.conditions if c.id == cid), str(cid))

    def mode(self, cid: str) -> str:
        """The teaching mode of condition `cid` ("" when unknown, e.g. a design read off a CSV)."""
        return next((c.mode for c in self.conditions if c.id == cid), "")

    def mode_has(self, cid: str, capability: str) -> bool:
        """Whether condition `cid`'s teaching mode has `capability`, as the mode itself says
        (`study.session.modes`: "demonstrates", "edits", "opens_editor"); False when the mode is
        unknown (a design read off a CSV) or not registered."""
        from study.session.modes import REGISTRY

        mode = REGISTRY.get(self.mode(cid))
        return bool(getattr(mode, capability)) if mode is not None else False

    def level_name(self, level: str) -> str:
        """A between-subjects level's name as the protocol gives it (the id when it gives none)."""
        return next((name for lid, name in self.between_levels if lid == level), str(level))

    def task_name(self, task: str) -> str:
        """A task's name as tables show it: the profile's, else the id capitalised (underscores as spaces)."""
        return self.profile.task_names.get(task, str(task).replace("_", " ").capitalize())

    @property
    def pairs(self) -> list[tuple[str, str]]:
        """Every unordered pair of condition ids (i < j in protocol order): the pairwise comparisons."""
        ids = self.ids
        return [(ids[i], ids[j]) for i in range(len(ids)) for j in range(i + 1, len(ids))]

    def condition_id(self, text: Any) -> str | None:
        """A condition id from an id or a name as people type them ('kgui', 'K-GUI', 'Kinesthetic')."""
        if text is None:
            return None
        key = _norm(str(text))
        if not key:
            return None
        for c in self.conditions:
            if key in (_norm(c.id), _norm(c.name)):
                return c.id
        if self.profile.name == "kurenkov2015":
            return _PAPER_ALIASES.get(key) if _PAPER_ALIASES.get(key) in self.ids else None
        return None

    # -- measures ------------------------------------------------------------------------------
    def measures(self) -> list[Measure]:
        """Every within-subject measure this design collects, in report order."""
        out = [Measure("teaching_time_s", "Teaching time (s)", "time", 0.0, self.teaching_limit_s)]
        for inst in self.instruments_after:
            out += instrument_measures(inst, self.own_instruments)
        return out

    # -- the protocol's own instruments ------------------------------------------------------------
    def own_in(self, scope: str) -> list:
        """The own instruments (study.survey.Instrument) asked "before", "after" (each condition) or "final"."""
        names = {"before": self.instruments_before, "after": self.instruments_after}.get(scope, self.instruments_final)
        return [self.own_instruments[n] for n in names if n in self.own_instruments]

    def own_columns(self) -> list[tuple[str, str, Any]]:
        """(column, kind, instrument) of every own-instrument column of the tidy table, in survey
        order: an instrument's score (kind "score", see `has_score`), then its items (kind
        likert | choice | number | text; the column is the item's id)."""
        out: list[tuple[str, str, Any]] = []
        for scope in ("before", "after", "final"):
            for inst in self.own_in(scope):
                if has_score(inst, scope):
                    out.append((inst.name, "score", inst))
                out += [(q.id, q.kind, inst) for q in inst.questions]
        return out

    @property
    def has_preference(self) -> bool:
        """The final survey asks the preferred condition."""
        return "preference" in self.instruments_final

    @property
    def measure_keys(self) -> list[str]:
        """The tidy-table columns the analysis plan may test: the measures, the two robustness
        counts and, if asked, the preference."""
        keys = [m.key for m in self.measures()] + ["env_successes", "env_task_successes"]
        return keys + (["preference"] if self.has_preference else [])

    def plan_or_default(self) -> AnalysisPlan:
        """The declared analysis plan, else the default plan for this many conditions and these measures."""
        if self.plan is not None:
            return self.plan
        return self.default_plan()

    def default_plan(self, groups: int | None = None) -> AnalysisPlan:
        """The default plan for this design (`groups`: independent groups of a between-subjects
        layout), its rationale saying whether a protocol or only a CSV failed to declare one."""
        why = ("default plan (the protocol declares no [analysis] table)" if self.protocol is not None
               else "default plan (no protocol: the design was read off the data)")
        return AnalysisPlan.default(self.k, self.measure_keys, groups, why)

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def from_protocol(cls, proto: Any, source: str = "") -> "Design":
        """A study.protocol.Protocol -> Design (the paper's profile when the plan or name says so)."""
        names = [c.name or c.id for c in proto.conditions]
        # a name shared by several conditions (a session logged before protocols were checked for
        # it) is labelled with each one's id, so that no two columns of the report look alike
        shared = {n.strip().lower() for n in names if sum(m.strip().lower() == n.strip().lower() for m in names) > 1}
        conds = tuple(ConditionInfo(c.id, f"{n.strip()} ({c.id})" if n.strip().lower() in shared else n, c.mode,
                                    getattr(c, "learn_method", "paper"))
                      for c, n in zip(proto.conditions, names))
        own = getattr(proto, "own_instruments", {})
        keys = ["teaching_time_s"] + [m.key for i in proto.surveys_after_condition
                                      for m in instrument_measures(i, own)]
        keys += ["env_successes", "env_task_successes"]
        keys += ["preference"] if "preference" in proto.surveys_final else []
        declared = getattr(proto, "between", None)
        lconds = (tuple((lv.id, lv.conditions or proto.condition_ids) for lv in declared.levels)
                  if declared and any(lv.conditions for lv in declared.levels) else ())
        plan = AnalysisPlan.from_protocol(proto.raw, len(conds), keys, _plan_groups(lconds))
        prof_name = plan.profile or (proto.name if proto.name in PROFILES else None)
        between = plan.between or (declared.factor if declared else None)
        levels = (tuple((lv.id, lv.name) for lv in declared.levels)
                  if declared and declared.factor == between else ())
        return cls(conds, tuple(proto.tasks), float(proto.teaching_limit_s), float(proto.warning_s),
                   tuple(proto.surveys_after_condition), tuple(proto.surveys_final), plan,
                   PROFILES.get(prof_name, Profile(prof_name or "generic")),
                   between, levels, lconds if declared and declared.factor == between else (),
                   proto.name, source or f"the protocol {proto.name!r}"
                   + (f" ({Path(proto.path).name})" if proto.path else ""), proto.sha256, proto.raw,
                   tuple(getattr(proto, "surveys_before", ())), dict(getattr(proto, "own_instruments", {})),
                   getattr(proto, "task_assignment", "by_position"))

    @classmethod
    def from_table(cls, conditions: Sequence[str], names: dict[str, str], tasks: Sequence[str],
                   columns: Iterable[str], limit: float | None = None, source: str = "",
                   how: str = "") -> "Design":
        """A design read off a CSV's contents: the paper's protocol when it is the paper's design.

        The conditions are the CSV's condition values (in order of first appearance), the tasks its
        skill values; instruments are the measure columns present (difficulty, tlx_*, sus_*; the
        caller passes those that hold values). `how` says in words how the design was read (the
        report prints it after `source`), by default a CSV's columns.
        When the conditions are the paper's (K, G, KG) and the tasks among its three, the paper's
        protocol supplies names, limit, plan and profile.
        """
        cols = set(columns)
        src = source or "the CSV's contents"
        try:
            from study.protocol import DEFAULT_PROTOCOL, load_protocol
            paper = load_protocol(DEFAULT_PROTOCOL)
        except Exception:  # noqa: BLE001 - no protocol file: a generic design below
            paper = None
        if (paper is not None and set(conditions) <= set(paper.condition_ids) and
                len(set(conditions)) == len(paper.condition_ids) and set(tasks) <= set(paper.tasks)):
            d = cls.from_protocol(paper, f"{src}: its conditions "
                                         f"and tasks are the paper's, so the paper's protocol "
                                         f"({Path(DEFAULT_PROTOCOL).name}) supplies the condition order, "
                                         "names, teaching limit and analysis plan")
            after = tuple(i for i in ("difficulty", "nasa_tlx", "sus") if _has_instrument(i, cols))
            return dataclasses.replace(d, instruments_after=after,
                                       teaching_limit_s=limit or d.teaching_limit_s)
        conds = tuple(ConditionInfo(c, names.get(c, c)) for c in conditions)
        after = tuple(i for i in ("difficulty", "nasa_tlx", "sus") if _has_instrument(i, cols))
        how = how or ("conditions in the order they first appear in its condition column, tasks from "
                      "its skill column, instruments from the measure columns that hold values")
        return cls(conds, tuple(tasks), limit, None, after,
                   ("preference",) if "preference" in cols else (), None, Profile("generic"),
                   None, (), (), "", f"{src} (read off the data: {how})")

    def with_plan(self, raw_protocol: dict | None) -> "Design":
        """A copy whose analysis plan is read from a protocol's [analysis] (as parsed TOML)."""
        return dataclasses.replace(self, plan=AnalysisPlan.from_protocol(raw_protocol, self.k,
                                                                         self.measure_keys))


def _plan_groups(level_conditions: tuple) -> int | None:
    """The number of independent groups when each level gets one condition (a between-subjects
    study), else None (the conditions are compared within participants)."""
    if level_conditions and max(len(c) for _, c in level_conditions) == 1:
        return len({c[0] for _, c in level_conditions})
    return None


def has_score(inst: Any, scope: str) -> bool:
    """Whether an own instrument has a score column: asked after each condition with Likert items
    (the score is a measure), or elsewhere with two or more (one item's score would repeat it)."""
    n = len(inst.likert_items)
    return n >= 1 if scope == "after" else n >= 2


def instrument_measures(inst: str, own: dict | None = None) -> list[Measure]:
    """The measures an after-condition instrument adds (study.survey defines the instruments; `own`:
    the protocol's own, by id: a Likert one's score, the mean of its Likert items with reverse items
    reversed, is a measure named by the instrument's id)."""
    from study import survey

    if own and inst in own:
        items = own[inst].likert_items
        if not items:
            return []
        lo, hi = items[0].low, items[0].high
        what = f"mean of {len(items)} items" if len(items) > 1 else "one item"
        return [Measure(inst, f"{own[inst].title} ({lo}-{hi})", "score" if len(items) > 1 else "likert",
                        lo, hi, tuple(items[0].labels), inst)]

    if inst == "difficulty":
        q = survey.INSTRUMENTS["difficulty"].questions[0]
        return [Measure("difficulty", "Difficulty rating", "likert", q.low, q.high, tuple(q.labels),
                        "difficulty")]
    if inst == "nasa_tlx":
        out = [Measure("tlx_overall", "NASA-TLX overall (raw, 0-100)", "score", 0, 100,
                       ("very low", "very high"), "nasa_tlx")]
        for q, key in zip(survey.INSTRUMENTS["nasa_tlx"].questions, TLX_SUBSCALES):
            out.append(Measure(f"tlx_{key}", f"NASA-TLX {key} (0-100)", "score", q.low, q.high,
                               tuple(q.labels), "nasa_tlx"))
        return out
    if inst == "sus":
        return [Measure("sus_score", "SUS score (0-100)", "score", 0, 100, ("worst", "best"), "sus")]
    return []


def tlx_scores(answers: dict[str, Any]) -> dict[str, float | None]:
    """Raw TLX: each subscale's answer and their unweighted mean (None if a subscale is missing)."""
    out: dict[str, float | None] = {}
    vals = []
    for key in TLX_SUBSCALES:
        v = answers.get(f"tlx_{key}")
        v = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
        out[f"tlx_{key}"] = v
        vals.append(v)
    out["tlx_overall"] = sum(vals) / len(vals) if all(v is not None for v in vals) else None
    return out


def sus_score(answers: dict[str, Any]) -> float | None:
    """The standard SUS score (Brooke 1996): odd items contribute x - 1, even items 5 - x; x 2.5."""
    from study import survey

    vals = {k: v for k, v in answers.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    return survey.sus_score({k: int(v) for k, v in vals.items()})


def _has_instrument(inst: str, cols: set) -> bool:
    if inst == "difficulty":
        return "difficulty" in cols
    if inst == "nasa_tlx":
        return "tlx_overall" in cols or any(f"tlx_{k}" in cols for k in TLX_SUBSCALES)
    if inst == "sus":
        return "sus_score" in cols or "sus_1" in cols
    return False


def _norm(s: str) -> str:
    return re.sub(r"[\s_\-–+]+", "", s.strip().lower())


#: how people write the paper's three modes (normalised: lower case, no spaces, '-', '+', '_')
_PAPER_ALIASES = {_norm(k): v for k, v in {
    "k": "K", "kin": "K", "kinesthetic": "K", "kinaesthetic": "K", "kinesthetic teaching": "K",
    "g": "G", "gui": "G", "gui teaching": "G",
    "kg": "KG", "k-gui": "KG", "kgui": "KG", "kin+gui": "KG", "kinesthetic+gui": "KG",
    "kinesthetic-gui": "KG", "kinesthetic then gui": "KG", "kinesthetic with gui": "KG",
    "k-g": "KG", "kinesthetic and gui": "KG", "kinesthetic followed by gui": "KG",
}.items()}


def paper_condition_ids(values: Sequence[str]) -> list[str] | None:
    """The paper's condition ids when every value names one of its modes ('Kinesthetic', 'k-gui'), else None."""
    ids = [_PAPER_ALIASES.get(_norm(v)) for v in values]
    return list(dict.fromkeys(ids)) if ids and all(ids) else None
