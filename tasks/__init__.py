"""The task registry: a plain dict, written out by hand. To add a task that reuses a head,
write one file in tasks/, add one line here, and name it under `tasks:` in a config."""

from tasks.ball_goal import BallGoalTask
from tasks.field_lines import FieldLinesTask
from tasks.robot_pose import RobotPoseTask

TASKS = {
    "ball_goal": BallGoalTask,
    "field_lines": FieldLinesTask,
    "robot_pose": RobotPoseTask,
}
