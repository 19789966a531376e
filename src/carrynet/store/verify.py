"""``carrynet verify DIR``: check a whole result store without changing it.

Every record ``runs/*.json`` and the files it lists (:func:`carrynet.store.integrity.check_run`,
sha256 included), the two tables (readable, the sha256 the manifest recorded when the study
finished, every ok row backed by a verified record), the index (``index.json``: every entry
what its verified record says) and the manifest (present and readable).
With ``quarantine=True`` the runs and tables that fail are moved to ``quarantine/`` (the next
``carrynet reproduce`` redoes the runs and rebuilds the tables); nothing is ever deleted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.parquet as pq

from carrynet.errors import ConfigError
from carrynet.store.files import TMP_SUFFIX, read_json
from carrynet.store.index import INDEX, index_disagreements, read_index
from carrynet.store.integrity import Problem, Quarantine, RunCheck, check_run, sha256_file
from carrynet.store.layout import MANIFEST, RUN_FILES, RUNS_TABLE, SUMMARY_TABLE, Layout
from carrynet.store.manifest_shape import check_manifest
from carrynet.store.paths import shown
from carrynet.store.safeio import file_problem


@dataclass
class VerifyReport:
    """What :func:`verify_store` found. ``problems`` are what make the store not clean;
    ``notes`` are harmless findings (files without a record, temporary files, quarantine)."""

    root: Path
    n_runs_ok: int = 0
    n_runs_failed: int = 0  # verified records of runs that failed (a result, not damage)
    n_runs_bad: int = 0
    n_files_ok: int = 0
    tables_ok: list[str] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    quarantined_to: Path | None = None
    #: the reports of the stores inside this one (``readings/<name>/``)
    subs: list[VerifyReport] = field(default_factory=list)

    @property
    def clean(self) -> bool:
        """No problem here nor in a sub-store."""
        return not self.problems and all(s.clean for s in self.subs)

    @property
    def all_problems(self) -> list[Problem]:
        """The problems of this store and of its sub-stores."""
        return [*self.problems, *(p for s in self.subs for p in s.all_problems)]

    def lines(self, top: Path | None = None) -> list[str]:
        """The summary line, one ``bad:`` line per problem, then the notes; then the same
        for each sub-store, its paths relative to ``top`` (default this store's root)."""
        top = top or self.root
        rel = lambda p: p.relative_to(top) if p.is_relative_to(top) else p  # noqa: E731
        where = "" if self.root == top else f"{rel(self.root)}: "
        head = (
            f"{self.root}: {self.n_runs_ok + self.n_runs_failed} runs verified "
            f"({self.n_runs_failed} of them recorded as failed), {self.n_files_ok} run files "
            f"ok, {self.n_runs_bad} runs bad; tables ok: "
            f"{', '.join(self.tables_ok) or 'none'}; {len(self.problems)} problems"
        )
        out = [head] + [f"bad: {p.line(top)}" for p in self.problems]
        out += [f"note: {where}{n}" for n in self.notes]
        if self.quarantined_to is not None:
            out.append(f"moved to {rel(self.quarantined_to)} (the next reproduce redoes them)")
        for sub in self.subs:  # each sub-store's lines (readings/<name>/)
            out += sub.lines(top)
        return out


def _check_tables(layout: Layout, manifest: dict, records: dict[str, RunCheck], rep) -> None:
    sums = manifest.get("tables") or {}
    complete = manifest.get("status") == "complete"
    for name in (RUNS_TABLE, SUMMARY_TABLE):
        path = layout.root / name
        why = file_problem(path, layout.root)
        if why == "missing":
            if complete:
                rep.problems.append(Problem(path, "missing (the manifest says complete)"))
            continue
        if why is not None:  # a FIFO, a device, a link out of the store: never opened
            rep.problems.append(Problem(path, why))
            continue
        try:
            pq.read_metadata(path)
        except Exception as exc:  # noqa: BLE001 - any reader error means unreadable
            rep.problems.append(Problem(path, f"cannot be read ({type(exc).__name__})"))
            continue
        if not complete:
            rep.notes.append(
                f"{name}: not checked against the manifest (status "
                f"{manifest.get('status')!r}: a study is running or was killed)"
            )
        elif name not in sums:
            rep.problems.append(Problem(path, "has no checksum in the manifest (an older store)"))
            continue
        elif sha256_file(path) != sums[name]:
            rep.problems.append(
                Problem(path, "does not match the checksum in the manifest (edited or corrupt)")
            )
            continue
        if name == RUNS_TABLE and not _rows_backed(layout, path, records, rep):
            continue
        rep.tables_ok.append(name)


def _check_index(layout: Layout, records: dict[str, RunCheck], rep) -> None:
    """``index.json`` (:mod:`carrynet.store.index`): a damaged one is a note (a study ignores
    it and checks every run in full); an entry that disagrees with its verified record is a
    problem (a study would take its row from it)."""
    path = layout.root / INDEX
    if not os.path.lexists(path):
        return
    entries, _ = read_index(path)
    if entries is None:
        rep.notes.append(
            f"{INDEX} does not check (ignored: the next study checks every run in full "
            "and writes it again)"
        )
        return
    verified = {rid: chk.record for rid, chk in records.items() if chk.ok}
    bad = index_disagreements(entries, verified)
    if bad:
        rep.problems.append(
            Problem(
                path,
                f"{len(bad)} entries disagree with their verified records (first {bad[0]}: "
                "edited behind its checksum); delete it, the next study writes it again",
            )
        )


def _rows_backed(layout: Layout, path: Path, records: dict[str, RunCheck], rep) -> bool:
    """Every ok row of runs.parquet has a verified ok record."""
    runs = pq.read_table(path, columns=["run_id", "status"]).to_pandas()
    ok_ids = runs.loc[runs["status"] == "ok", "run_id"].astype(str).unique()
    missing = sorted(  # the first named is the smallest run id, whatever the table's order
        rid
        for rid in ok_ids
        if not (rid in records and records[rid].ok and records[rid].record["status"] == "ok")
    )
    if missing:
        rep.problems.append(
            Problem(
                path,
                f"{len(missing)} ok rows without a verified record "
                f"(first {missing[0]}: see runs/{missing[0]}.json)",
            )
        )
    return not missing


def verify_store(root: str | Path, *, quarantine: bool = False) -> VerifyReport:
    """Check the store at ``root`` (see the module); ``quarantine``: move what fails to
    ``root/quarantine/<time>/``. A directory that is not a store raises ConfigError."""
    layout = Layout(root)
    if not layout.root.is_dir() or (
        not layout.runs_dir.is_dir() and not os.path.lexists(layout.manifest_path)
    ):
        raise ConfigError(
            f"{shown(layout.root)} is not a carrynet result store (no runs/, no {MANIFEST})"
        )
    rep = VerifyReport(layout.root)
    kind = file_problem(layout.manifest_path, layout.root)
    manifest = read_json(layout.manifest_path) if kind is None else None
    if isinstance(manifest, dict):
        check_manifest(manifest, layout.manifest_path)  # the wrong shape: exit 2
    else:
        why = kind or "cannot be read (not JSON: torn or corrupt)"
        rep.problems.append(Problem(layout.manifest_path, why))
        manifest = {}
    records: dict[str, RunCheck] = {}
    ids = sorted(p.stem for p in layout.runs_dir.glob("*.json")) if layout.runs_dir.is_dir() else []
    for rid in ids:
        chk = check_run(layout, rid)
        records[rid] = chk
        if chk.problems:
            rep.n_runs_bad += 1
            rep.problems += chk.problems
        elif chk.record["status"] == "ok":
            rep.n_runs_ok += 1
        else:
            rep.n_runs_failed += 1
        if chk.ok:
            rep.n_files_ok += len(chk.record.get("files", []))
    _check_tables(layout, manifest, records, rep)
    _check_index(layout, records, rep)
    _notes(layout, records, rep)
    for sub in sub_stores(layout.root):  # readings/<name>/ and any store inside this one
        rep.subs.append(verify_store(sub, quarantine=quarantine))
    if quarantine and rep.problems:
        q = Quarantine(layout)
        for chk in records.values():
            if chk.problems:
                q.put_run(chk)
        for p in rep.problems:
            if p.path.name in (RUNS_TABLE, SUMMARY_TABLE, INDEX) and p.path.exists():
                q.put(p.path, p.reason)
        rep.quarantined_to = q.dir
    return rep


def sub_stores(root: Path) -> list[Path]:
    """The stores inside the store ``root`` (``readings/<name>/``, and any a later command
    adds): directories, two levels down at most and outside the store's own folders, that
    hold a ``manifest.json`` or a ``runs/``; symbolic links are not followed."""
    own = {"runs", "traces", "series", "packets", "quarantine", "report"}
    found = []
    for first in sorted(p for p in root.iterdir() if p.name not in own) if root.is_dir() else []:
        for d in (first, *(sorted(first.iterdir()) if _real_dir(first) else [])):
            if _real_dir(d) and (
                os.path.lexists(d / MANIFEST) or _real_dir(d / "runs")
            ):  # fmt: skip
                found.append(d)
    return found


def _real_dir(p: Path) -> bool:
    return p.is_dir() and not p.is_symlink()


def _notes(layout: Layout, records: dict[str, RunCheck], rep: VerifyReport) -> None:
    listed = {
        layout.file_path(k, rid)
        for rid, chk in records.items()
        if chk.record is not None
        for k in chk.record.get("files", [])
    }
    stray = tmp = 0
    for kind in RUN_FILES:
        d = layout.file_path(kind, "x").parent
        for p in d.glob("*") if d.is_dir() else []:
            if p.name.endswith(TMP_SUFFIX):
                tmp += 1
            elif p not in listed:
                stray += 1
    tmp += sum(
        1 for d in (layout.root, layout.runs_dir) if d.is_dir() for _ in d.glob(f".*{TMP_SUFFIX}")
    )
    if stray:
        rep.notes.append(
            f"{stray} run files not listed by any verified record (left by a "
            "killed or redone run; harmless: a run that needs one rewrites it)"
        )
    if tmp:
        rep.notes.append(
            f"{tmp} temporary files (left by a killed writer; the next study removes them)"
        )
    q = layout.quarantine_dir
    if q.is_dir():
        n = sum(1 for p in q.rglob("*") if p.is_file() and p.name != "reasons.json")
        rep.notes.append(f"{n} files set aside earlier in {q.name}/ (kept; delete when done)")
