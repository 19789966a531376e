"""The claims re-evaluated under each alternative reading of the paper
(:mod:`carrynet.store.readings`), and the ones whose verdict moves.

A column reading is evaluated on the main store with the claims' metrics substituted; an
override reading on its sub-store ``readings/<name>/`` (written by ``carrynet reproduce``),
for the claims of the experiments it reran. Nothing here simulates.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import pandas as pd

from carrynet.report.claims import MISSING, VERDICTS, Claim, claims_table, load_claims
from carrynet.report.tables import fmt_ci
from carrynet.store.reader import StoreReader
from carrynet.store.readings import Reading, reading_dir, readings

#: columns of the table of moved claims
MOVED_COLUMNS = ("id", "claim", "paper", "unit", "carrynet", "verdict", "reading value",
                 "reading verdict")  # fmt: skip


@dataclass
class ReadingResult:
    """One reading in the report: ``status`` is "" when evaluated, else why not;
    ``affected`` all claims the reading touches (default and reading value and verdict),
    ``moved`` those whose verdict changes."""

    reading: Reading
    status: str
    affected: pd.DataFrame
    moved: pd.DataFrame

    @property
    def counts(self) -> str:
        """``default: a reproduced, ... -> reading: ...`` over the affected claims."""
        if self.affected.empty:
            return ""

        def one(col: str) -> str:
            v = self.affected[col].value_counts()
            return ", ".join(f"{int(v.get(k, 0))} {k}" for k in VERDICTS if v.get(k, 0))

        return (
            f"{len(self.affected)} claims; as implemented: {one('verdict')}; under this "
            f"reading: {one('reading verdict')}"
        )


def _affected(reading: Reading, claims: list[Claim]) -> list[tuple[Claim, Claim]]:
    """(claim as implemented, claim under the reading) for each claim the reading touches."""
    if reading.kind == "columns":
        return [(c, replace(c, metric=reading.metric(c.metric))) for c in claims
                if reading.metric(c.metric) != c.metric]  # fmt: skip
    return [(c, c) for c in claims if c.experiment in reading.experiments]


def _status(reading: Reading, store: StoreReader) -> tuple[str, StoreReader | None]:
    """Why the reading cannot be evaluated ("" when it can) and the store to evaluate it on."""
    if reading.kind == "columns":
        have = set(store.summary["metric"])
        if not any(alt in have for _, alt in reading.columns):
            alts = ", ".join(alt for _, alt in reading.columns)
            why = "comm-only store" if not store.has_plant else "store written before them"
            return f"not available: the store has none of {alts} ({why})", None
        return "", store
    sub = reading_dir(store.root, reading.name)
    if not (sub / "runs.parquet").is_file():
        return (
            "not run: `carrynet reproduce` (without --no-readings) writes "
            f"readings/{reading.name}/",
            None,
        )
    return "", StoreReader(sub)


def evaluate_reading(
    reading: Reading, store: StoreReader, claims: list[Claim] | None = None
) -> ReadingResult:
    """The claims ``reading`` affects, evaluated as implemented (on ``store``) and under the
    reading (on ``store`` with the substituted metrics, or on the reading's sub-store)."""
    claims = load_claims() if claims is None else claims
    empty = pd.DataFrame(columns=list(MOVED_COLUMNS))
    status, where = _status(reading, store)
    pairs = _affected(reading, claims)
    if where is None or not pairs:
        return ReadingResult(reading, status or "no claim is affected", empty, empty)
    base = claims_table(store, [a for a, _ in pairs])
    alt = claims_table(where, [b for _, b in pairs])
    df = pd.DataFrame(
        {
            "id": base["id"],
            "claim": base["claim"],
            "paper": base["paper"],
            "unit": base["unit"],
            "carrynet": _values(base),
            "verdict": base["verdict"],
            "reading value": _values(alt),
            "reading verdict": alt["verdict"],
        }
    )
    df = df[(df["verdict"] != MISSING) | (df["reading verdict"] != MISSING)].reset_index(drop=True)
    moved = df[df["verdict"] != df["reading verdict"]].reset_index(drop=True)
    return ReadingResult(reading, "" if len(df) else "no affected claim in this store", df, moved)


def _values(t: pd.DataFrame) -> list[str]:
    return [fmt_ci(m, lo, hi) for m, lo, hi in zip(t["carrynet"], t["ci95_lo"], t["ci95_hi"],
                                                   strict=True)]  # fmt: skip


def readings_report(store: StoreReader) -> list[ReadingResult]:
    """Every registered reading evaluated on ``store``."""
    claims = load_claims()
    return [evaluate_reading(r, store, claims) for r in readings()]
