"""Training logs a person can read: a progress bar, a text log, a CSV, TensorBoard.

Every scalar goes to all sinks at once; the CSV is what the plotting code and the
tests read, TensorBoard is for people who prefer it (optional dependency).
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

from tqdm import tqdm

from unimax.atomic import atomic_write_text


class RunLog:
    def __init__(
        self,
        out_dir: str | Path,
        total_samples: int,
        initial_samples: int = 0,
        tensorboard: bool = True,
        quiet: bool = False,
        deadline: float | None = None,
        initial_wall_s: float = 0.0,
    ) -> None:
        """``deadline`` (a ``time.time()``): the run also stops then, so the bar shows ``time_left``
        as the sooner of the deadline and the sample budget at the current rate (tqdm's own ETA
        only knows the sample budget). A resumed run passes its checkpoint's ``initial_samples``
        and ``initial_wall_s``, so ``wall_s`` continues and TensorBoard drops the events that were
        logged after the checkpoint (``purge_step``)."""
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._text = open(self.out_dir / "train.log", "a", buffering=1)
        self._csv_path = self.out_dir / "scalars.csv"
        self._csv_fields: list[str] | None = None
        if self._csv_path.exists():
            with open(self._csv_path) as f:
                header = f.readline().strip()
            self._csv_fields = header.split(",") if header else None
        self._writer = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self._writer = SummaryWriter(str(self.out_dir / "tb"), purge_step=initial_samples + 1 if initial_samples else None)
            except ImportError:
                self._writer = None
        self._bar = tqdm(total=total_samples, initial=initial_samples, unit="samples", unit_scale=True, dynamic_ncols=True, disable=quiet, smoothing=0.1)
        self._t0 = time.time()
        self._wall0 = float(initial_wall_s)
        self._s0 = initial_samples
        self._total = total_samples
        self._deadline = deadline

    def wall_s(self) -> float:
        """Seconds of training so far, across resumes."""
        return self._wall0 + time.time() - self._t0

    def text(self, line: str) -> None:
        self._text.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {line}\n")

    def scalars(self, step: int, values: dict[str, float]) -> None:
        """Log one row; ``step`` is the sample count."""
        row = {"samples": step, "wall_s": round(self.wall_s(), 3), **{k: float(v) for k, v in values.items()}}
        if self._csv_fields is None:
            self._csv_fields = list(row)
            with open(self._csv_path, "w", newline="") as f:
                csv.DictWriter(f, self._csv_fields).writeheader()
        elif new_fields := [k for k in row if k not in self._csv_fields]:
            self._widen_csv(new_fields)
        with open(self._csv_path, "a", newline="") as f:
            csv.DictWriter(f, self._csv_fields, extrasaction="ignore").writerow(row)
        if self._writer is not None:
            for k, v in values.items():
                self._writer.add_scalar(k, float(v), step)
        self.text(" ".join(f"{k}={float(v):.4g}" for k, v in row.items()))

    def _widen_csv(self, new_fields: list[str]) -> None:
        """Rewrite scalars.csv with ``new_fields`` added to its header (earlier rows leave them empty).

        A run resumed with a setting that logs more (e.g. a reward term switched on) would otherwise
        lose those columns for the rest of the run."""
        with open(self._csv_path, newline="") as f:
            rows = list(csv.DictReader(f))
        self._csv_fields = [*self._csv_fields, *new_fields]
        out = io.StringIO()
        writer = csv.DictWriter(out, self._csv_fields)
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(self._csv_path, out.getvalue())

    def per_clip(self, step: int, clip_names: list[str], episodes: dict) -> None:
        """Append per-clip style reward and episode length to ``per_clip.csv`` (long format)."""
        path = self.out_dir / "per_clip.csv"
        new = not path.exists()
        with open(path, "a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(["samples", "clip", "style_reward", "episode_length"])
            for name, r, l in zip(clip_names, episodes["clip_reward"], episodes["clip_episode_length"]):
                w.writerow([step, name, f"{r:.5g}", f"{l:.5g}"])

    def progress(self, samples_now: int, postfix: dict[str, float]) -> None:
        self._bar.n = samples_now
        elapsed = max(time.time() - self._t0, 1e-9)
        rate = (samples_now - self._s0) / elapsed
        extra = {}
        if self._deadline is not None:
            by_samples = (self._total - samples_now) / rate if rate > 0 else float("inf")
            left = max(0.0, min(self._deadline - time.time(), by_samples))
            extra["time_left"] = f"{int(left // 60)}:{int(left % 60):02d}"
        self._bar.set_postfix({"sps": f"{rate:,.0f}", **extra, **{k: f"{v:.3g}" for k, v in postfix.items()}}, refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        self._bar.close()
        self._text.close()
        if self._writer is not None:
            self._writer.close()


def read_scalars(path: str | Path) -> dict[str, list[float]]:
    """Columns of a ``scalars.csv`` as float lists."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: [float(r[k]) if r.get(k) not in (None, "") else float("nan") for r in rows] for k in rows[0]}
