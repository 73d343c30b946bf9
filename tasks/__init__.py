"""The built-in task types, one file each (ball_goal, field_lines, robot_pose).

They are registered as entry points of the group `unified_net.tasks` in the project's
pyproject.toml, the same door a plugin package uses (see unified_net/core/registry.py and the
README's "Writing a task plugin"). To add a built-in task: write its file here, add one
entry-point line there, reinstall (`make install`), and name it under `tasks:` in a config.
"""
