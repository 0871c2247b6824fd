"""`design.json`: the design written beside a report's tidy.csv, so the CSV re-analyses alone.

A tidy.csv holds the data but not the study: which conditions in which order, which instruments
were asked (an empty column of a question never asked is not missing data), the declared plan,
the between-subjects factor, the presentation profile. `write` stores the protocol the analysis
used (the TOML as parsed, as session logs store it) and its sha256; `study analyze
report/tidy.csv` without `--protocol` finds the file (`protocol_beside`) and analyses with that
protocol, so it prints the same tests, p values and signs as the report it came from.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

FILE_NAME = "design.json"
FORMAT = "ckf-study design 1"


def write(out: Path, design: Any, tidy_name: str = "tidy.csv", exclusions: dict | None = None,
          measures: list[str] | None = None) -> Path | None:
    """design.json beside `tidy_name` in `out` (None when the design came from no protocol).
    `measures`: the measures the report analysed (tidy.csv has a column for every measure the
    design names; one the input never had stays out of the re-analysis too)."""
    if getattr(design, "protocol", None) is None:
        return None
    doc = {"format": FORMAT, "tidy": tidy_name, "protocol": design.protocol,
           "protocol_sha256": design.sha256, "design_source": design.source,
           "measures": measures, "exclusions": exclusions}
    f = Path(out) / FILE_NAME
    f.write_text(json.dumps(doc, indent=1, default=str) + "\n")
    return f


def protocol_beside(csv_path: Path):
    """(the Protocol, the measures analysed) of the design.json beside `csv_path` that names it,
    else None."""
    from analysis.tidy_data import AnalysisInputError
    from study.protocol import ProtocolError, protocol_from_dict

    f = Path(csv_path).parent / FILE_NAME
    if not f.is_file():
        return None
    try:
        doc = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise AnalysisInputError(f"{f}: not readable as the design of {Path(csv_path).name} ({e}). Fix: "
                                 "restore it from the report folder, or give --protocol") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("tidy") != Path(csv_path).name:
        return None
    try:
        proto = protocol_from_dict(doc.get("protocol"), str(f), str(doc.get("protocol_sha256") or ""))
    except ProtocolError as e:
        raise AnalysisInputError(f"{f}: its protocol is not valid ({e}). Fix: give --protocol") from None
    measures = doc.get("measures")
    return proto, (list(measures) if isinstance(measures, list) else None)
