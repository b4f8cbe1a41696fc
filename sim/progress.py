"""Progress of a flight or a campaign: a rich progress bar on a terminal, plain lines otherwise.

``flight_progress(total_s, stream)`` and ``campaign_progress(total, stream)`` are context managers yielding an
object with ``update(...)``. On a terminal (``stream.isatty()``) they draw a rich bar that refreshes in place;
otherwise (a pipe, a log, CI) they print one plain line every ``PLAIN_EVERY_S`` of simulated time, or one per
finished flight, so a log stays readable.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from typing import IO, Protocol

PLAIN_EVERY_S = 10.0


class FlightProgress(Protocol):
    def update(self, t_s: float, status: str) -> None: ...


class CampaignProgress(Protocol):
    def update(self, done: int, passed: int, text: str) -> None: ...


def _is_tty(stream: IO[str]) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


class _PlainFlight:
    def __init__(self, total_s: float, stream: IO[str]) -> None:
        self.total_s = total_s
        self.stream = stream
        self.wall0 = time.perf_counter()
        self._next = 0.0

    def update(self, t_s: float, status: str) -> None:
        if t_s + 1e-9 < self._next and t_s < self.total_s - 1e-9:
            return
        self._next = t_s + PLAIN_EVERY_S
        wall = time.perf_counter() - self.wall0
        speed = t_s / wall if wall > 0 else 0.0
        print(f"  t {t_s:6.1f} / {self.total_s:.0f} s  {status}  ({speed:.1f}x)", file=self.stream, flush=True)


class _RichFlight:
    def __init__(self, progress: object, task: object) -> None:
        self.progress = progress
        self.task = task

    def update(self, t_s: float, status: str) -> None:
        self.progress.update(self.task, completed=t_s, status=status)  # type: ignore[attr-defined]


@contextlib.contextmanager
def flight_progress(total_s: float, stream: IO[str], label: str = "sim") -> Iterator[FlightProgress]:
    if not _is_tty(stream):
        yield _PlainFlight(total_s, stream)
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(file=stream)
    columns = (
        TextColumn(f"{label} [progress.percentage]{{task.completed:6.1f}}/{total_s:.0f} s"),
        BarColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[status]}"),
    )
    with Progress(*columns, console=console, transient=False) as progress:
        task = progress.add_task(label, total=total_s, status="")
        yield _RichFlight(progress, task)


class _PlainCampaign:
    def __init__(self, total: int, stream: IO[str]) -> None:
        self.total = total
        self.stream = stream

    def update(self, done: int, passed: int, text: str) -> None:
        print(f"  [{done}/{self.total}] {passed} passed  {text}", file=self.stream, flush=True)


class _RichCampaign:
    def __init__(self, progress: object, task: object) -> None:
        self.progress = progress
        self.task = task

    def update(self, done: int, passed: int, text: str) -> None:
        self.progress.update(self.task, completed=done, passed=passed, last=text)  # type: ignore[attr-defined]


@contextlib.contextmanager
def campaign_progress(total: int, stream: IO[str], label: str = "campaign") -> Iterator[CampaignProgress]:
    if not _is_tty(stream):
        yield _PlainCampaign(total, stream)
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(file=stream)
    columns = (
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[passed]} passed"),
        TimeElapsedColumn(),
        TextColumn("{task.fields[last]}"),
    )
    with Progress(*columns, console=console) as progress:
        task = progress.add_task(label, total=total, passed=0, last="")
        yield _RichCampaign(progress, task)
