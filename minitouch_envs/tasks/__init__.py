"""The four MiniTouch tasks."""

from minitouch_envs.tasks.base import Camera, HandStart, Outcome, Task
from minitouch_envs.tasks.opening import Opening
from minitouch_envs.tasks.picking import Picking
from minitouch_envs.tasks.playing import Playing
from minitouch_envs.tasks.pushing import Pushing

#: Task classes by name.
TASKS: dict[str, type[Task]] = {"playing": Playing, "pushing": Pushing, "opening": Opening, "picking": Picking}

__all__ = ["TASKS", "Camera", "HandStart", "Opening", "Outcome", "Picking", "Playing", "Pushing", "Task"]
