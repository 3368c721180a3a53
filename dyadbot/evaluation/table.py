"""Markdown tables of an `EvaluationResult` (like the paper's Tables 3 and 5), plus rules."""

from __future__ import annotations

import math

from dyadbot.evaluation.results import EvaluationResult, RowResult

DASH = "—"


def num(v: float | None, digits: int = 3) -> str:
    """3 significant digits; — for NaN / missing."""
    if v is None or not math.isfinite(v):
        return DASH
    if abs(v) < 1e-9:  # rounding noise of an exact zero
        return "0"
    if abs(v) < 10 ** -digits:
        return f"{v:.{digits - 1}e}"
    mag = math.floor(math.log10(abs(v)))
    if mag >= digits:
        return f"{v:,.0f}"
    return f"{v:.{max(0, digits - 1 - mag)}f}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def role_table(result: EvaluationResult, role: str) -> str:
    speaker = role == "speaker"
    header = ["", "FGD ↓", "FD pose ↓", "FD vel ↓"]
    header += ["BC"] if speaker else []
    header += ["Var time", "Var seeds", "face L2 ↓", "face LVD ↓", "CCC body ↑", "CCC face ↑"]
    rows = []
    for r in result.rows:
        m = getattr(r, role)
        cells = [r.label, num(m.fgd), num(m.fd_pose), num(m.fd_vel)]
        cells += [num(m.bc)] if speaker else []
        cells += [num(m.var_time), num(m.var_seeds), num(m.face_l2), num(m.face_lvd),
                  num(m.ccc_body), num(m.ccc_face)]
        rows.append(cells)
    return _table(header, rows)


def dyad_table(result: EvaluationResult) -> str:
    gt = result.row("ground truth")
    header = ["", "TLCC peak r", "lag (s)", "r at lag 0", "|Δ peak| vs GT ↓", "|Δ lag| vs GT (s) ↓"]
    rows = []
    for r in result.rows:
        d = r.dyad
        dp = dl = float("nan")
        if gt is not None and r is not gt:
            dp = abs(d.tlcc_peak - gt.dyad.tlcc_peak)
            dl = abs(d.tlcc_lag_s - gt.dyad.tlcc_lag_s)
        rows.append([r.label, num(d.tlcc_peak), num(d.tlcc_lag_s), num(d.tlcc_zero), num(dp), num(dl)])
    return _table(header, rows)


def rules_table(result: EvaluationResult) -> str:
    header = ["", "nod after phrase end", "nod chance", "nod lift", "nod delay (s)",
              "stroke lift", "stroke lift +1 s", "arm elevation happy − sad (°)"]
    rows = []
    for r in result.rows:
        u = r.rules
        edit = DASH
        if u.edit_effect_deg is not None and math.isfinite(u.edit_effect_deg):
            edit = f"{u.edit_effect_deg:+.1f} ({u.edit_high_deg:.1f} vs {u.edit_low_deg:.1f})"
        lift = u.nod_hit / u.nod_chance if u.nod_chance > 0 else float("nan")
        rows.append([r.label, num(u.nod_hit), num(u.nod_chance), num(lift), num(u.nod_delay_s),
                     num(u.stroke_lift), num(u.stroke_control), edit])
    return _table(header, rows)


def markdown(result: EvaluationResult, command: str | None = None) -> str:
    s = result.settings
    seeds = s.get("seeds", [])
    clips = f"{result.clips} clip{'' if result.clips == 1 else 's'}"
    head = [f"Held-out data: `{result.data}`, {clips}, {result.seconds / 60:.1f} min; "
            f"seeds {', '.join(map(str, seeds))}; temperature {s.get('temperature')}, "
            f"top-k {s.get('top_k')}; words {'on' if s.get('words') else 'off'}; "
            f"FGD extractor {result.extractor}."]
    if command:
        head.append(f"\n```sh\n{command}\n```")
    parts = ["\n".join(head), "### Speaker\n\n" + role_table(result, "speaker")]
    if not s.get("speaker_only"):
        parts += ["### Listener\n\n" + role_table(result, "listener"),
                  "### Speaker → listener coupling (motion-energy TLCC, lags ±2 s)\n\n"
                  + dyad_table(result),
                  "### Corpus rules\n\n" + rules_table(result)]
    parts.append(_footnote(result))
    return "\n\n".join(parts) + "\n"


def _footnote(result: EvaluationResult) -> str:
    lines = ["Ground truth: the Fréchet distances compare the first with the second half of "
             "every clip (the floor for two samples of real motion, each half the size); per-frame comparisons with itself are left "
             "out (—). BC, Var time, TLCC and the rules are what the other rows should come "
             "close to. Definitions: docs/evaluation.md."]
    lines += [f"Note: {n}" for n in result.notes]
    return "\n".join(lines)


def print_rows(rows: list[RowResult]) -> None:  # pragma: no cover - debugging aid
    for r in rows:
        print(r.label, r.speaker, r.listener, r.dyad, r.rules)
