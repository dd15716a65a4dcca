"""Commands of the viewer and the gripper: `springmesh view`, `springmesh grasp`."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the viewer's and gripper's commands to the springmesh app."""
