"""Live progress of a run on stderr: a ``rich`` bar on a terminal, one plain line anywhere else."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn


def progress_line(status: dict[str, Any], label: str = "explore") -> str:
    """The run's status (``Harness.status``) as one plain line."""
    phase = "going home" if status.get("phase") == "home" else label
    return (f"{phase}: coverage {status['coverage'] * 100:.1f} %, {status['distance_m']:.1f} m, "
            f"{status['steps']} steps, {status['places']} places, {status['decisions_per_s']:.1f} decisions/s, "
            f"{status['interventions']} interventions, {status['wall_s']:.0f} s")


class ProgressDisplay:
    """Live progress of a run on stderr, called with each ``Harness.status``.

    On a terminal it is a ``rich`` progress bar of the coverage with the distance, steps, places,
    decisions per second, interventions and wall time, redrawn in place. Anywhere else (CI, a pipe, a
    file) it draws nothing while the run goes on and writes one plain ``progress_line`` when closed,
    so logs hold no escape codes.

    Args:
        label: What the run does (``explore``, ``reach``); the way home shows as ``going home``.
        console: Where to draw (default: a console on stderr).
    """

    def __init__(self, label: str = "explore", *, console: Console | None = None):
        self.console = console or Console(stderr=True)
        self.label = label
        self.last: dict[str, Any] | None = None
        self._progress: Progress | None = None
        self._task: TaskID | None = None
        if self.console.is_terminal:
            self._progress = Progress(
                TextColumn("{task.description:<10}"), BarColumn(bar_width=30),
                TextColumn("{task.percentage:5.1f} %"), TextColumn("{task.fields[distance_m]:7.1f} m"),
                TextColumn("step {task.fields[steps]:>4}"), TextColumn("places {task.fields[places]:>4}"),
                TextColumn("{task.fields[decisions_per_s]:4.1f} dec/s"),
                TextColumn("interventions {task.fields[interventions]}"), TextColumn("{task.fields[wall_s]:5.0f} s"),
                console=self.console, refresh_per_second=4)
            self._progress.start()
            self._task = self._progress.add_task(label, total=100.0, distance_m=0.0, steps=0, places=0,
                                                 decisions_per_s=0.0, interventions=0, wall_s=0.0)

    def __call__(self, status: dict[str, Any]) -> None:
        """Show ``status``."""
        self.last = status
        if self._progress is not None and self._task is not None:
            description = "going home" if status.get("phase") == "home" else self.label
            self._progress.update(self._task, completed=100.0 * status["coverage"], description=description,
                                  distance_m=status["distance_m"], steps=status["steps"], places=status["places"],
                                  decisions_per_s=status["decisions_per_s"], interventions=status["interventions"],
                                  wall_s=status["wall_s"])

    def close(self) -> None:
        """Stop the bar (it stays on screen), or write the plain final line when not on a terminal."""
        if self._progress is not None:
            self._progress.stop()
            self._progress = None
        elif self.last is not None:
            self.console.print(progress_line(self.last, self.label), markup=False, highlight=False, soft_wrap=True)
            self.last = None

    def __enter__(self) -> ProgressDisplay:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
