"""``sessile config schema`` and ``sessile config default``."""
from __future__ import annotations

import json

import typer

from ..config import Config, dump_toml


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Print the configuration schema or a default TOML file.", no_args_is_help=True)

    @group.command("schema")
    def schema() -> None:
        """Print the JSON schema of the configuration."""
        typer.echo(json.dumps(Config.model_json_schema(), indent=2))

    @group.command("default")
    def default() -> None:
        """Print the default configuration as TOML."""
        typer.echo(dump_toml(Config()), nl=False)

    app.add_typer(group, name="config")
