"""Training progress for people: step/total, [elapsed<ETA], running loss, the last validation figures.

On a terminal one line is rewritten in place (carriage return), at most every `min_interval`
seconds; anywhere else (CI, a log file, nohup) one plain line is written per validation or log
interval instead, so the file stays readable. Messages (`message`) go through the same object so
they never land in the middle of a half-drawn bar. The machine-readable history is not written
here: `train_network` hands every entry to its `record` callable (the CLI's `--log-json` file).
"""
from __future__ import annotations

import shutil
import sys
import time
from typing import Callable, TextIO


def clock_text(seconds: float) -> str:
    """9:05, 1:02:03."""
    seconds = max(int(round(seconds)), 0)
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class Progress:
    """One stage at a time (`start`): `update` after every step, `report` with every history entry."""

    def __init__(self, stream: TextIO | None = None, tty: bool | None = None, min_interval: float = 0.2,
                 clock: Callable[[], float] = time.monotonic, width: int | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.min_interval = min_interval
        self.clock = clock
        self.width = width       # of the terminal line (None: asked each time, it can be resized)
        self._drawn = 0          # characters of the bar now on the terminal line (0: none)
        self._last_draw = -1e18
        self.label, self.total, self.first, self.done = "", 0, 0, 0
        self.every: int | None = None
        self.started = clock()
        self.loss: float | None = None
        self.metrics: dict = {}
        self.best: dict | None = None

    # -- stages -------------------------------------------------------------------------------
    def start(self, label: str, total: int, done: int = 0, every: int | None = None) -> None:
        """A new stage of `total` steps, `done` of them already done (a resumed run). Without a
        terminal, `every` > 0 writes a plain line every that many steps (else only `report` does)."""
        self.finish()
        self.label, self.total, self.first, self.done, self.every = label, total, done, done, every
        self.started = self.clock()
        self.loss, self.metrics, self.best = None, {}, None
        self._last_draw = -1e18
        if self.tty:
            self._draw(force=True)

    def update(self, done: int, loss: float | None = None) -> None:
        """After each step: `loss` is the running loss (the mean since the last report)."""
        self.done = done
        if loss is not None:
            self.loss = loss
        if self.tty:
            self._draw(force=done >= self.total)
        elif self.every and (done % self.every == 0 or done >= self.total):
            self._line(self.text())

    def report(self, entry: dict) -> None:
        """A history entry (step, loss and, with validation scans, precision / recall / F1)."""
        self.done = int(entry.get("step", entry.get("refine_step", self.done)))
        if "loss" in entry:
            self.loss = float(entry["loss"])
        metrics = {k: float(entry[k]) for k in ("precision", "recall", "f1") if k in entry}
        if metrics:
            self.metrics = metrics
            if self.best is None or metrics.get("f1", -1.0) > self.best["f1"]:
                self.best = {"f1": metrics.get("f1", -1.0), "step": self.done}
        if self.tty:
            self._draw(force=True)
        else:
            self._line(self.text())

    def restore_best(self, f1: float, step: int) -> None:
        """The best F1 a resumed run had already seen."""
        if f1 >= 0:
            self.best = {"f1": f1, "step": step}

    def message(self, text: str) -> None:
        """A line of its own; on a terminal the bar is cleared first and drawn again below it."""
        if self.tty and self._drawn:
            self.stream.write("\r" + " " * self._drawn + "\r")
            self._drawn = 0
            self._line(text)
            if self.label:
                self._draw(force=True)
        else:
            self._line(text)

    def finish(self) -> None:
        """Ends the stage: on a terminal the bar's last state stays on its line."""
        if self.tty and self._drawn:
            self._draw(force=True)
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = 0
        self.label = ""

    # -- text ---------------------------------------------------------------------------------
    def text(self) -> str:
        elapsed = self.clock() - self.started
        parts = [self.label, f"{self.done}/{self.total}"]
        if self.total:
            parts.append(f"{100 * self.done / self.total:3.0f}%")
        ran = self.done - self.first
        if 0 < ran and self.done < self.total:   # [elapsed<remaining], as tqdm writes it
            parts.append(f"[{clock_text(elapsed)}<{clock_text(elapsed / ran * (self.total - self.done))}]")
        else:
            parts.append(f"[{clock_text(elapsed)}]")
        if self.loss is not None:
            parts.append(f"loss {self.loss:.4f}")
        if self.metrics:
            m = self.metrics
            parts.append("val " + " ".join(f"{name} {m[key]:.3f}" for name, key in
                                           (("P", "precision"), ("R", "recall"), ("F1", "f1")) if key in m))
        if self.best is not None and self.best["f1"] >= 0:
            parts.append(f"best F1 {self.best['f1']:.3f} @{self.best['step']}")
        return "  ".join(parts)

    def _draw(self, force: bool = False) -> None:
        now = self.clock()
        if not self.label or (not force and now - self._last_draw < self.min_interval):
            return
        self._last_draw = now
        # Never wider than the terminal: a wrapped line cannot be rewritten with a carriage return.
        width = self.width or max(shutil.get_terminal_size((100, 20)).columns - 1, 20)
        text = self.text()[:width]
        self.stream.write("\r" + text + " " * max(self._drawn - len(text), 0))
        self.stream.flush()
        self._drawn = len(text)

    def _line(self, text: str) -> None:
        self.stream.write(text + "\n")
        self.stream.flush()
