"""Progress of a run, drawn only by the parent process from the workers' messages.

Workers never print: they send small dicts (``{"generation": 3, "generations": 100,
"best": 0.61}``) and the runner forwards them here. On a terminal one rich display shows jobs
done/total, running, failed, the ETA and each running job's last report; elsewhere (CI,
a pipe) plain timestamped lines, with each job's reports throttled.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import Any, TextIO

from rich.console import Console, Group
from rich.live import Live
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table


def format_report(data: Mapping[str, Any]) -> str:
    """'gen 5/100 best 0.532' for an evolution, 'key=value ...' otherwise."""
    parts, rest = [], dict(data)
    if "generation" in rest:
        gen, total = rest.pop("generation"), rest.pop("generations", None)
        parts.append(f"gen {gen}/{total}" if total is not None else f"gen {gen}")
    for key, value in rest.items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        parts.append(f"{key} {text}" if key == "best" else f"{key}={text}")
    return " ".join(parts)


def _duration(seconds: float) -> str:
    seconds = max(0, int(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class ProgressSink:
    """Receives run events; this base class ignores them (``--quiet``)."""

    def begin(self, title: str, total: int, already: int, to_run: int) -> None: ...

    def submitted(self, job_id: str, name: str) -> None: ...

    def started(self, job_id: str) -> None: ...

    def reported(self, job_id: str, data: Mapping[str, Any]) -> None: ...

    def finished(
        self, job_id: str, name: str, status: str, wall_s: float | None, error: str | None = None
    ) -> None: ...

    def note(self, text: str) -> None: ...

    def end(self) -> None: ...


class _Counts:
    def __init__(self) -> None:
        self.title, self.total, self.already, self.to_run = "", 0, 0, 0
        self.ok = self.failed = self.skipped = 0
        self.t0 = time.monotonic()
        self.names: dict[str, str] = {}
        self.running: dict[str, float] = {}  # job id -> start (monotonic)
        self.last: dict[str, str] = {}  # job id -> last report text

    @property
    def n_finished(self) -> int:
        return self.ok + self.failed + self.skipped

    def eta(self) -> float | None:
        ran = self.ok + self.failed
        left = self.to_run - self.n_finished
        if ran == 0 or left <= 0:
            return None
        return (time.monotonic() - self.t0) / self.n_finished * left


class LogProgress(ProgressSink, _Counts):
    """Plain lines for logs: one per finished job, reports at most every ``every_s``."""

    def __init__(self, stream: TextIO | None = None, every_s: float = 30.0) -> None:
        _Counts.__init__(self)
        self.stream = stream or sys.stdout
        self.every_s = every_s
        self._last_print: dict[str, float] = {}

    def _line(self, text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        print(f"{stamp} {self.title} {text}", file=self.stream, flush=True)

    def begin(self, title: str, total: int, already: int, to_run: int) -> None:
        _Counts.__init__(self)  # one sink may show several experiments in turn
        self.title, self.total, self.already, self.to_run = title, total, already, to_run
        self.t0 = time.monotonic()
        self._line(f"{total} jobs: {already} already stored, {to_run} to run")

    def submitted(self, job_id: str, name: str) -> None:
        self.names[job_id] = name

    def started(self, job_id: str) -> None:
        self.running[job_id] = time.monotonic()

    def reported(self, job_id: str, data: Mapping[str, Any]) -> None:
        now = time.monotonic()
        if now - self._last_print.get(job_id, -1e9) >= self.every_s:
            self._last_print[job_id] = now
            self._line(f"  {self.names.get(job_id, job_id)}: {format_report(data)}")

    def finished(
        self, job_id: str, name: str, status: str, wall_s: float | None, error: str | None = None
    ) -> None:
        self.running.pop(job_id, None)
        setattr(self, status, getattr(self, status) + 1)
        eta = self.eta()
        took = f" ({wall_s:.1f} s)" if wall_s is not None else ""
        tail = f": {error}" if error else ""
        eta_text = f", eta {_duration(eta)}" if eta is not None else ""
        self._line(f"[{self.n_finished}/{self.to_run}{eta_text}] {status} {name}{took}{tail}")

    def note(self, text: str) -> None:
        self._line(text)

    def end(self) -> None:
        self._line(
            f"finished: {self.ok} ok, {self.failed} failed, {self.skipped} skipped, "
            f"{self.to_run - self.n_finished} left, {_duration(time.monotonic() - self.t0)}"
        )


class RichProgress(ProgressSink, _Counts):
    """One live display: a bar (done/total, ETA), counts, and a row per running job."""

    def __init__(self, console: Console | None = None) -> None:
        _Counts.__init__(self)
        self.console = console or Console()
        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
            console=self.console,
            auto_refresh=False,
        )
        self.task = self.bar.add_task("", total=1)
        self.live: Live | None = None

    def _render(self) -> Group:
        self.bar.update(
            self.task,
            completed=self.n_finished,
            description=f"{escape(self.title)}  [green]{self.ok} ok[/] "
            f"[red]{self.failed} failed[/] {len(self.running)} running",
        )
        table = Table(box=None, show_header=False, padding=(0, 1))
        now = time.monotonic()
        for job_id, start in list(self.running.items())[:20]:
            table.add_row(
                escape(self.names.get(job_id, job_id)),
                _duration(now - start),
                escape(self.last.get(job_id, "")),
            )
        if len(self.running) > 20:
            table.add_row(f"... {len(self.running) - 20} more", "", "")
        return Group(self.bar, table)

    def _refresh(self) -> None:
        if self.live is not None:
            self.live.update(self._render(), refresh=True)

    def begin(self, title: str, total: int, already: int, to_run: int) -> None:
        _Counts.__init__(self)  # one sink may show several experiments in turn
        self.title, self.total, self.already, self.to_run = title, total, already, to_run
        self.t0 = time.monotonic()
        self.bar.update(self.task, total=max(to_run, 1))
        self.console.print(
            f"{title}: {total} jobs, {already} already stored, {to_run} to run", markup=False
        )
        self.live = Live(self._render(), console=self.console, refresh_per_second=4, transient=True)
        self.live.start()

    def submitted(self, job_id: str, name: str) -> None:
        self.names[job_id] = name

    def started(self, job_id: str) -> None:
        self.running[job_id] = time.monotonic()
        self._refresh()

    def reported(self, job_id: str, data: Mapping[str, Any]) -> None:
        self.last[job_id] = format_report(data)
        self._refresh()

    def finished(
        self, job_id: str, name: str, status: str, wall_s: float | None, error: str | None = None
    ) -> None:
        self.running.pop(job_id, None)
        self.last.pop(job_id, None)
        setattr(self, status, getattr(self, status) + 1)
        if status == "failed":
            self.console.print(f"[red]failed[/] {escape(name)}: {escape(error or '')}")
        self._refresh()

    def note(self, text: str) -> None:
        self.console.print(text, markup=False)

    def end(self) -> None:
        if self.live is not None:
            self.live.stop()
            self.live = None
        self.console.print(
            f"{self.title}: {self.ok} ok, {self.failed} failed, "
            f"{self.skipped} skipped, {self.to_run - self.n_finished} left "
            f"({_duration(time.monotonic() - self.t0)})",
            markup=False,
        )


def make_progress(quiet: bool = False, stream: TextIO | None = None) -> ProgressSink:
    """Rich on a terminal, log lines otherwise, nothing with ``quiet``."""
    if quiet:
        return ProgressSink()
    stream = stream or sys.stdout
    if stream.isatty():
        return RichProgress(Console(file=stream))
    return LogProgress(stream)
