"""Per-epoch learning curves: a CSV for DVC plots and the paper's Fig. 5 as a PNG.

One row per validation (every epoch by default): the epoch (fractional where the time budget
ended one part-way), the step, the seconds of training (validation included),
the means of the training metrics over the batches since the previous row, the validation
metrics and the lr. The rows live in the callback's state, hence in every checkpoint: a resumed
run rewrites the same file, continued, never a duplicate or a gap.
"""

from __future__ import annotations

import csv
import io
import math
import time
from pathlib import Path

import lightning as L

from ellipsemap.data.store import atomic_write_bytes

TRAIN_COLUMNS = ("loss", "loss_symmetric", "objective")
VAL_COLUMNS = ("loss", "loss_symmetric", "objective", "mse", "mae")
COLUMNS = (
    ("epoch", "step", "seconds")
    + tuple(f"train_{c}" for c in TRAIN_COLUMNS)
    + tuple(f"val_{c}" for c in VAL_COLUMNS)
    + ("lr",)
)


def write_csv(path, rows) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(Path(path), lambda f: f.write(buf.getvalue().encode()))


def read_csv(path) -> list[dict]:
    with open(path, newline="") as f:
        return [
            {k: float(v) if v not in ("", None) else None for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


class EpochCurves(L.Callback):
    """Writes ``path`` (CSV, :data:`COLUMNS`) after every validation; rank 0 only."""

    def __init__(self, path):
        self.path = Path(path)
        self.rows: list[dict] = []
        self._offset, self._start = 0.0, None  # seconds of training before this process, its start
        self._reset()

    def seconds(self) -> float:
        """Wall-clock seconds of training (validation included) over every resume."""
        return self._offset + (time.monotonic() - self._start if self._start is not None else 0.0)

    def on_train_start(self, trainer, pl_module):
        self._start = time.monotonic()

    def on_train_end(self, trainer, pl_module):
        self._offset, self._start = self.seconds(), None

    def _reset(self):
        self._sums = dict.fromkeys(TRAIN_COLUMNS, 0.0)
        self._n = 0

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        n = outputs["n"]
        for k in TRAIN_COLUMNS:
            self._sums[k] += float(outputs["metrics"][k]) * n
        self._n += n

    def on_validation_epoch_end(self, trainer, pl_module):
        if trainer.sanity_checking:
            return
        m = trainer.callback_metrics
        per_epoch = trainer.num_training_batches
        epoch = (
            trainer.global_step / per_epoch
            if per_epoch and math.isfinite(per_epoch)
            else trainer.current_epoch + 1
        )
        row = {
            "epoch": round(float(epoch), 3),
            "step": trainer.global_step,
            "seconds": round(self.seconds(), 2),
        }
        for k in TRAIN_COLUMNS:
            row[f"train_{k}"] = self._sums[k] / self._n if self._n else None
        for k in VAL_COLUMNS:
            row[f"val_{k}"] = float(m[f"val/{k}"]) if f"val/{k}" in m else None
        row["lr"] = float(trainer.optimizers[0].param_groups[0]["lr"]) if trainer.optimizers else None
        self.rows.append(row)
        self._reset()
        if trainer.is_global_zero:
            write_csv(self.path, self.rows)

    def state_dict(self):
        return {"rows": list(self.rows), "sums": dict(self._sums), "n": self._n, "seconds": self.seconds()}

    def load_state_dict(self, state):
        self.rows = list(state.get("rows", []))
        self._sums = dict(state.get("sums", dict.fromkeys(TRAIN_COLUMNS, 0.0)))
        self._n = int(state.get("n", 0))
        self._offset = float(state.get("seconds", 0.0))


def plot_loss_curves(curves: dict, path, title: str = "Loss per epoch (Fig. 5)") -> Path:
    """``curves = {net: rows}`` -> PNG of the train and val eq. (1) loss per epoch, per net."""
    import matplotlib  # the Agg backend chosen here, where the figure is drawn, not on import

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for i, (net, rows) in enumerate(curves.items()):
        color = f"C{i}"
        epochs = [r["epoch"] for r in rows]
        for key, style, what in (("train_loss", "-", "train"), ("val_loss", "--", "val")):
            values = [math.nan if r.get(key) is None else r[key] for r in rows]
            ax.plot(
                epochs,
                values,
                style,
                marker="." if len(rows) < 30 else None,
                color=color,
                label=f"{net} {what}",
            )
    ax.set_xlabel("epoch")
    ax.set_ylabel("eq. (1) loss (m)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
    return path
