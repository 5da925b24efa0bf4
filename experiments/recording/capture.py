"""Where a run's captured episodes go: its Rerun recording and its videos.

:class:`RunCapture` opens the ``--record`` file when the run has an episode to record (at a
free name: ``PATH-2.rrd``... if ``PATH`` exists, so an earlier run's recording is never
overwritten), logs each finished episode's recording into it, counts the videos the workers
wrote (``--video``), and closes the file, whatever way the run ends.
"""

from __future__ import annotations

import logging
from pathlib import Path

from experiments.running.episodes import EpisodeOutcome
from experiments.running.outputs import free_path
from experiments.running.run import RunOptions

log = logging.getLogger(__name__)


class RunCapture:
    """The recording and videos of one run (a context manager; see the module doc).

    Args:
        options: the run's options (``record``, ``video``).
        application_id: the recording's Rerun application id.
        needed: whether any episode to run is to be recorded (else no file is opened).
    """

    def __init__(self, options: RunOptions, application_id: str, needed: bool = True) -> None:
        self.options = options
        self.application_id = application_id
        self.needed = needed and options.record is not None
        self._recorder = None
        #: The recording written (None: none), and how many videos the episodes wrote.
        self.path: Path | None = None
        self.videos = 0

    def __enter__(self) -> RunCapture:
        if self.needed:
            from experiments.recording.recorder import RunRecorder

            self.path = free_path(self.options.record)
            if self.path != self.options.record:
                log.warning("--record %s exists: recording to %s", self.options.record,
                            self.path)  # fmt: skip
            self._recorder = RunRecorder(self.path, application_id=self.application_id)
        return self

    def log(self, outcome: EpisodeOutcome) -> None:
        """Keep what a finished episode captured."""
        if self._recorder is not None and outcome.recording is not None:
            self._recorder.log_episode(outcome.recording)
        self.videos += bool(outcome.video)

    def __exit__(self, *exc_info) -> None:
        if self._recorder is not None:
            self._recorder.close()
