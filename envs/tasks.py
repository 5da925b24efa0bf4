"""The former path of the base task, kept for the imports that still use it.

The base task is :mod:`envs.task` (:class:`~envs.task.RailTask`, :class:`~envs.task.TaskMonitor`,
:func:`~envs.task.compile_task`); :func:`make_task`, which reads the skill registry, is in
:mod:`envs.skills` (also ``envs.make_task``).  ``experiments/bench/sim.py`` imports
``make_task`` from here: remove this module once it imports ``envs.make_task``.
"""

from envs.skills import make_task
from envs.task import EpisodeState, RailTask, TaskMonitor, compile_task

__all__ = ["EpisodeState", "RailTask", "TaskMonitor", "compile_task", "make_task"]
