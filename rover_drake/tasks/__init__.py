"""The three real-robot tasks of the paper (pick_place, push_button, stack_bowls), their conditions, scene
sampling, success predicates and scripted experts. See rover_drake/tasks/README.md for the table of regions,
colours and shapes per condition.

    task = get_task("pick_place")
    scene = task.sample_scene(seed=0, condition="unseen_object")
"""

from __future__ import annotations

from rover_drake.tasks.base import CONDITIONS, Scene, SceneObject, Task
from rover_drake.tasks.pick_place import PickPlace
from rover_drake.tasks.push_button import PushButton
from rover_drake.tasks.stack_bowls import StackBowls

TASKS = {t.name: t for t in (PickPlace, PushButton, StackBowls)}
TASK_NAMES = tuple(TASKS)


def get_task(name: str) -> Task:
    """The task called `name`; raises ValueError listing the known names otherwise."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; expected one of {', '.join(TASK_NAMES)}")
    return TASKS[name]()


def task_conditions() -> list[tuple[str, str]]:
    """Every (task, condition) pair that exists: the paper's seven real-robot columns."""
    return [(n, c) for n, t in TASKS.items() for c in t.conditions]


__all__ = ["CONDITIONS", "Scene", "SceneObject", "Task", "TASKS", "TASK_NAMES", "get_task", "task_conditions"]
