"""Loss curves: rows appended to CSV files as training goes, and a PNG plot of them."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from dyadbot.atomic import atomic_output


class CurveLog:
    """Append-only CSV of metric rows keyed by `step`; resuming drops rows after the resume step.

    The columns are fixed by the first row written; later keys outside them are ignored.
    """

    def __init__(self, path: Path, resume_step: int | None = None):
        self.path = Path(path)
        self.columns: list[str] | None = None
        if self.path.is_file():
            rows = read_curve(self.path)
            if resume_step is None:
                rows = []
            keep = [r for r in rows if r.get("step", math.inf) <= (resume_step or 0)]
            if rows:
                self.columns = list(rows[0])
            self._rewrite(keep)

    def append(self, row: dict[str, float]) -> None:
        if self.columns is None:
            self.columns = ["step", *[k for k in row if k != "step"]]
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(self.columns)
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([_fmt(row.get(c)) for c in self.columns])

    def _rewrite(self, rows: list[dict]) -> None:
        if self.columns is None:
            self.path.unlink(missing_ok=True)
            return
        with atomic_output(self.path) as tmp, open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            for r in rows:
                w.writerow([_fmt(r.get(c)) for c in self.columns])


def read_curve(path: Path) -> list[dict[str, float]]:
    """Rows of a curve CSV as floats (blank cells are NaN)."""
    with open(path, newline="") as f:
        return [{k: float(v) if v not in ("", None) else math.nan for k, v in r.items()}
                for r in csv.DictReader(f)]


def plot_curves(train_csv: Path, val_csv: Path | None, png: Path, title: str = "") -> None:
    """Loss (and validation loss) against step, log scale; codebook perplexity when logged."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = read_curve(train_csv) if Path(train_csv).is_file() else []
    val = read_curve(val_csv) if val_csv is not None and Path(val_csv).is_file() else []
    if not train:
        return
    extra = "perplexity" in train[0]
    fig, axes = plt.subplots(1, 2 if extra else 1, figsize=(10 if extra else 6, 4), squeeze=False)
    ax = axes[0][0]
    for key in [k for k in train[0] if "loss" in k or k.endswith("_l1")]:
        ax.plot([r["step"] for r in train], [r[key] for r in train], label=key, lw=1)
    for key in [k for k in (val[0] if val else {}) if k != "step"]:
        ax.plot([r["step"] for r in val], [r[key] for r in val], "o-", ms=3, label=key)
    ax.set_xlabel("step")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.set_title(title or "training")
    if extra:
        ax2 = axes[0][1]
        ax2.plot([r["step"] for r in train], [r["perplexity"] for r in train], label="perplexity")
        ax2.set_xlabel("step")
        ax2.set_ylabel("codebook perplexity")
        ax2.set_title("codebook usage")
    fig.tight_layout()
    with atomic_output(png) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return f"{v:.6g}" if isinstance(v, float) else str(v)
