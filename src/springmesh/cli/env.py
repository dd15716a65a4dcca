"""The task environments: springmesh env list, springmesh env run."""

from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh.cli.options import JsonOut, parse_assignments
from springmesh.cli.output import emit

env_app = typer.Typer(
    help="Gymnasium task environments (docs/envs.md): list them, run a baseline policy.",
    no_args_is_help=True,
)


@env_app.command("list")
def list_envs(as_json: JsonOut = False) -> None:
    """The registered environments: id, tool, action size, horizon and what the task is."""
    from springmesh.envs import ENV_IDS, TASKS, _task_name

    rows = []
    for env_id in ENV_IDS:
        task = TASKS[_task_name(env_id)]
        rows.append({
            "id": env_id, "tool": task.tool, "actions": 1 if task.tool == "probe" else 5,
            "horizon": task.horizon,
            "task": " ".join((task.__doc__ or "").split()).split("; ")[0].split(". ")[0],
        })  # fmt: skip
    emit(rows, as_json, "springmesh environments")


@env_app.command("run")
def run(
    env_id: Annotated[str, typer.Argument(help="An id, with or without 'springmesh/'.")],
    policy: Annotated[str, typer.Option(help="scripted or random.")] = "scripted",
    episodes: Annotated[int, typer.Option(help="Episodes to run.")] = 10,
    num_envs: Annotated[int, typer.Option(help="Scenes stepped together (vector env).")] = 1,
    engine: Annotated[str, typer.Option(help="physx, msd or mujoco.")] = "msd",
    seed: Annotated[int, typer.Option(help="Seed of the first episode (then +1 each).")] = 0,
    workers: Annotated[
        int | None, typer.Option(help="Threads of the vector env (default: the cores).")
    ] = None,
    setting: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="An env setting KEY=VALUE (repeatable; JSON values): cells=[8,8], "
            'material={"k":80}, horizon=50, gripper=onrobot-rg2, ...',
        ),
    ] = None,
    video: Annotated[Path | None, typer.Option(help="Write the first scene to this MP4.")] = None,
    as_json: JsonOut = False,
) -> None:
    """Run a baseline policy on an environment: the success rate, the mean final metric and
    return, and env steps per second (resets included)."""
    from springmesh.envs.policies import POLICIES
    from springmesh.envs.run import run_episodes
    from springmesh.errors import check_choice

    check_choice("policy", policy, POLICIES)
    if video is not None:
        from springmesh.io import check_writable

        check_writable(video, (".mp4",), "video")
    settings: dict[str, Any] = {"engine": engine, **parse_assignments("--set", setting or [])}
    result = run_episodes(env_id, policy, episodes, num_envs, seed, video, workers, settings)
    if not as_json:
        result = {k: v for k, v in result.items() if k != "runs"}
    emit(result, as_json, f"{result['env_id']}: {policy}")


def register(app: typer.Typer) -> None:
    app.add_typer(env_app, name="env")
