"""``swingup systems``: the named systems, or one system's state, input, task and
parameters."""

from __future__ import annotations

import dataclasses
from typing import Annotated

import typer

from swingup.app.cli.common import Command, app, user_errors
from swingup.app.presets import system_preset
from swingup.systems import SYSTEMS, named_system


def _control(model) -> str:
    return "force [N] on the cart" if model.base == "cart" else "torque [N m] at a joint"


@app.command(cls=Command)
def systems(
    name: Annotated[str | None, typer.Argument(help="Describe this system.")] = None,
) -> None:
    """List the systems (`swingup run --system NAME` runs one), or describe one."""
    with user_errors():
        if name is None:
            width = max(map(len, SYSTEMS))
            for key, named in SYSTEMS.items():
                model = named.make()
                typer.echo(f"{key:<{width}}  {model.state_dim} states  {named.summary}")
            return
        named = named_system(name)
        model, task = named.make(), named.make().task
        units = [f"{n} [{u}]" for n, u in zip(model.state_names, model.state_units, strict=True)]
        parameters = {
            f.name: getattr(model, f.name)
            for f in dataclasses.fields(model)
            if f.name != "actuated"
        }
        lines = [
            f"{name}: {named.summary}",
            f"  state       {', '.join(units)}",
            f"  input       {_control(model)}",
            f"  angles      {', '.join(model.state_names[i] for i in task.angle_indices)} "
            "(wrapped to [-pi, pi))",
            f"  goal        {list(task.goal)}  (hanging: {[round(v, 4) for v in task.hanging]})",
            f"  goal error  ||W (x - goal)||, W = {list(task.weights)}, below {task.threshold}",
            f"  parameters  {', '.join(f'{k} = {v}' for k, v in parameters.items())}",
            f"  preset      {system_preset(name)}  (`swingup presets {system_preset(name)}`)",
        ]
        if task.cart_index is not None and task.track != float("inf"):
            lines.insert(-1, f"  rail        the cart must stay within +-{task.track} m")
        typer.echo("\n".join(lines))
