"""Independence of receivers in the ns-3 study (``carrynet study ns3``): the followers'
joint loss (:mod:`carrynet.analysis.receivers`) per scenario, ns-3 profile and phase, read
from the stored packet logs, as a table and a one-sentence finding per profile.

The parametric model gives each packet one fate shared by every follower, which is the
correlation ``phi = 1`` of any two followers' loss indicators; independent receivers have
``phi = 0``. Per run (seed), per phase window, ``phi`` is the mean over the follower pairs;
the table gives its mean over seeds with the 95 % Student-t interval. A phase is called
*independent* when ``|phi|`` is at most :data:`PHI_TOL`, *shared* when ``phi`` is at least
``1 - PHI_TOL``, else *partly shared*.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from carrynet.analysis.receivers import SENDER, joint_loss
from carrynet.report.page import Table
from carrynet.store.reader import StoreReader, config_get
from carrynet.store.stats import mean_ci

#: Status names of the stored packet logs (carrynet.net.packets.STATUS_NAMES) and their codes.
STATUS_CODES = {"delivered": 0, "erased": 1, "late": 2, "dropped": 3, "sender": SENDER}
#: ``phi`` within this of 0 (of 1) is called independent (shared).
PHI_TOL = 0.1
#: The ns-3 cells of the study (``<label>/ns3``) in table order.
NS3_LABELS = ("nominal", "harsh", "edge")
SCENARIOS = ("S0", "S1", "S2", "Baseline")
STATS = ("p_lost", "p_both", "independent", "phi")


def status_matrix(pk: pd.DataFrame, n_robots: int) -> np.ndarray:
    """``(P, N)`` int8 status codes of a stored packet log: its ``r{i}_status`` columns, or
    without them (a parametric log) the packet's one fate at every robot but its sender."""
    cols = [f"r{i}_status" for i in range(n_robots)]
    if all(c in pk.columns for c in cols):
        names = pk[cols].astype(str).to_numpy()
        return np.vectorize(STATUS_CODES.__getitem__, otypes=[np.int8])(names).reshape(names.shape)
    fate = pk["status"].astype(str).map(STATUS_CODES).to_numpy(dtype=np.int8)
    out = np.repeat(fate[:, None], n_robots, axis=1)
    out[np.arange(len(pk)), pk["sender"].to_numpy(dtype=np.int64)] = SENDER
    return out


def phase_windows(store: StoreReader, run_id: str) -> list[tuple[str, float, float]]:
    """``(name, start_s, end_s)`` of the run's channel phases within its mission."""
    cfg = store.config(run_id) or {}
    phases = cfg.get("channel", {}).get("phases") or []
    mission = cfg.get("mission", {})
    horizon = float(mission.get("n_segments", 20)) * float(mission.get("segment_s", 10.0))
    out = []
    for k, ph in enumerate(phases):
        end = float(phases[k + 1]["start_s"]) if k + 1 < len(phases) else horizon
        if float(ph["start_s"]) < horizon:
            out.append((ph.get("name") or f"phase{k}", float(ph["start_s"]), min(end, horizon)))
    return out


def cell_joint_loss(store: StoreReader, experiment: str, cell: str) -> pd.DataFrame:
    """One row per (seed, phase) of ``cell``: the :class:`JointLoss` of its follower pairs
    (columns ``seed, phase`` and :data:`STATS`); empty without stored packet logs."""
    rows = []
    runs = store.select(experiment, cell=cell)
    for rid, seed in zip(runs["run_id"], runs["seed"], strict=True):
        pk = store.packets(str(rid))
        cfg = store.config(str(rid)) or {}
        n_robots = config_get(cfg, "n_robots")
        if pk is None or n_robots is None:
            continue
        st = status_matrix(pk, int(n_robots))
        g = pk["gen_time_s"].to_numpy()
        for name, a, b in phase_windows(store, str(rid)):
            j = joint_loss(st, (g >= a) & (g < b))
            rows.append({"seed": int(seed), "phase": name,
                         **{k: getattr(j, k) for k in STATS}})  # fmt: skip
    return pd.DataFrame(rows, columns=["seed", "phase", *STATS])


def verdict(phi: float) -> str:
    """``independent``, ``shared`` or ``partly shared`` (see the module), ``no loss`` (nan)."""
    if math.isnan(phi):
        return "no loss"
    if abs(phi) <= PHI_TOL:
        return "independent"
    return "shared" if phi >= 1.0 - PHI_TOL else "partly shared"


def independence_table(store: StoreReader) -> pd.DataFrame:
    """Per scenario, ns-3 profile and phase: the mean over seeds of ``P(lost)``, ``P(both
    lost)``, ``P(lost_i) P(lost_j)``, ``phi`` with its 95 % interval, the verdict, and ``phi``
    of the parametric reference cell (the model: 1 whenever it loses)."""
    rows = []
    for sc in SCENARIOS:
        exp = f"ns3_{sc}"
        if store.select(exp).empty:
            continue
        for label in NS3_LABELS:
            got = cell_joint_loss(store, exp, f"{label}/ns3")
            if got.empty:
                continue
            ref = _reference(store, exp, label)
            model = cell_joint_loss(store, exp, ref)
            for phase in dict.fromkeys(got["phase"]):
                g = got[got["phase"] == phase]
                ci = mean_ci(g["phi"].to_numpy(dtype=float))
                m = model[model["phase"] == phase]["phi"].to_numpy(dtype=float)
                rows.append({
                    "scenario": sc, "profile": f"{label}-ns3", "phase": phase,
                    "seeds": len(g),
                    **{k: float(np.nanmean(g[k])) if g[k].notna().any() else math.nan
                       for k in ("p_lost", "p_both", "independent")},
                    "phi": ci.mean, "phi_lo": ci.lo, "phi_hi": ci.hi,
                    "verdict": verdict(ci.mean),
                    "model_phi": float(np.nanmean(m)) if np.isfinite(m).any() else math.nan,
                })  # fmt: skip
    return pd.DataFrame(rows)


def _reference(store: StoreReader, experiment: str, label: str) -> str:
    """The parametric cell the study compares ``<label>/ns3`` with: its ``ref_cell`` in the
    summary, else ``<label>/parametric``."""
    s = store.summary
    r = s[(s["experiment"] == experiment) & (s["cell"] == f"{label}/ns3")]
    if "ref_cell" in r.columns and not r.empty and isinstance(r["ref_cell"].iloc[0], str):
        return str(r["ref_cell"].iloc[0])
    return f"{label}/parametric"


def _f(v: float, digits: int = 3) -> str:
    return "-" if math.isnan(v) else f"{v:.{digits}g}"


def independence_findings(table: pd.DataFrame) -> list[tuple[str, str]]:
    """One sentence per ns-3 profile that loses anything: its followers' ``phi`` per phase
    (over the scenarios), the verdict, against the parametric model's shared fate."""
    out = []
    for profile in dict.fromkeys(table["profile"]) if not table.empty else ():
        t = table[table["profile"] == profile]
        if not np.isfinite(t["phi"]).any():
            continue
        parts = []
        for phase in dict.fromkeys(t["phase"]):
            p = t[t["phase"] == phase]
            lo, hi = np.nanmin(p["phi"]), np.nanmax(p["phi"])
            rng = _f(lo, 2) if _f(lo, 2) == _f(hi, 2) else f"{_f(lo, 2)}-{_f(hi, 2)}"
            parts.append(
                f"{phase} phi {rng} ({verdict(float(np.nanmean(p['phi'])))}; P(both lost) "
                f"{_f(float(np.nanmean(p['p_both'])))} against "
                f"{_f(float(np.nanmean(p['independent'])))} if independent)"
            )
        model = t["model_phi"].to_numpy()
        model_txt = (f"phi = {_f(float(np.nanmean(model)), 3)}" if np.isfinite(model).any()
                     else "phi = 1")  # fmt: skip
        out.append(("ns3", (
            f"Independence of receivers under {profile} ({', '.join(dict.fromkeys(t['scenario']))}"
            f"): {'; '.join(parts)}; the parametric model's one fate per packet is {model_txt}."
        )))  # fmt: skip
    return out


def independence_blocks(store: StoreReader) -> list[Table]:
    """The table as a report block (empty when the store holds no ns-3 study with loss)."""
    t = independence_table(store)
    if t.empty:
        return []
    view = t.copy()
    view["phi [95 % CI]"] = [
        f"{_f(m)} [{_f(lo)}, {_f(hi)}]"
        for m, lo, hi in zip(t["phi"], t["phi_lo"], t["phi_hi"], strict=True)
    ]
    cols = ["scenario", "profile", "phase", "seeds", "p_lost", "p_both", "independent",
            "phi [95 % CI]", "verdict", "model_phi"]  # fmt: skip
    return [Table("ns3_receivers", view[cols],
                  title="Independence of receivers: followers' joint loss, ns-3 against the "
                  "parametric model's one fate (phi = 1)", csv=t,
                  note="p_lost: a follower's loss; p_both: a pair's joint loss; independent: "
                  "p_i p_j; phi: the correlation of the pair's loss indicators (0: "
                  "independent, 1: one shared fate), mean over pairs, 95 % interval over "
                  "seeds; model_phi: the parametric reference cell's.")]  # fmt: skip
