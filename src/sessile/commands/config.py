"""``sessile config schema`` and ``sessile config default [--preset NAME | --study]``."""
from __future__ import annotations

import json

import typer

from ..config import Config, dump_toml, preset_config


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Print the configuration schema or a default TOML file.", no_args_is_help=True)

    @group.command("schema")
    def schema() -> None:
        """Print the JSON schema of the configuration."""
        typer.echo(json.dumps(Config.model_json_schema(), indent=2))

    @group.command("default")
    def default(
        preset: str = typer.Option("default", "--preset",
                                   help="'default' (fitted to the K-12 colony's domains), 'k12-lengths' (fitted to its "
                                        "lengths) or 'thesis' (literal §2.3)"),
        study: bool = typer.Option(False, "--study", help="print the default study file instead (sessile study)"),
    ) -> None:
        """Print the configuration of a preset as TOML (default: the fitted default)."""
        if study:
            from ..study.spec import default_study_toml

            typer.echo(default_study_toml(), nl=False)
            return
        typer.echo(dump_toml(preset_config(preset)), nl=False)

    app.add_typer(group, name="config")
