"""``comanwalk config show``: the resolved configuration as TOML (registered on the app in
:mod:`comanwalk.cli.app` as the ``config`` group):

    comanwalk config show [--config FILE] [--set SECTION.KEY=VALUE ...] [--servo S]

The printed text is a configuration file: saved and passed back with ``--config`` it gives
the same configuration (:func:`comanwalk.config.config_toml`).
"""

from __future__ import annotations

from pathlib import Path

import typer

from comanwalk import config as cfgmod
from comanwalk.cli.common import guard, servo_option, settings_option

__all__ = ["GROUPS", "show_command"]


def show_command(
    config: Path | None = typer.Option(
        None,
        "--config",
        help="TOML configuration to start from.",
        show_default="the built-in configuration",
    ),
    settings: list[str] | None = settings_option(),
    servo: str | None = servo_option(),
):
    """Print the resolved configuration (every setting, the file's and --set's applied) as
    TOML, ready to save and pass back with --config."""
    cfg = cfgmod.load(config) if config is not None else cfgmod.Config()
    cfg = cfgmod.with_servo(cfgmod.with_settings(cfg, settings), servo)
    typer.echo(cfgmod.config_toml(cfg), nl=False)


config_app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Show the configuration a command would run with.",
)
config_app.command("show")(guard(show_command))

#: Command groups (name → Typer app) registered on the main app.
GROUPS = {"config": config_app}
