"""The built-in skills, one module each: :mod:`envs.skills.press`, :mod:`~envs.skills.push`,
:mod:`~envs.skills.reach`, :mod:`~envs.skills.write`.  Importing this package registers them
(:mod:`envs.skill`)."""

from envs.skills.press import PRESS
from envs.skills.push import PUSH
from envs.skills.reach import REACH
from envs.skills.write import WRITE

__all__ = ["PRESS", "PUSH", "REACH", "WRITE"]
