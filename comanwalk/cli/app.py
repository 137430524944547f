"""The ``comanwalk`` application: every command registered once, each through the one error
handler (:func:`comanwalk.cli.common.guard`)."""

from __future__ import annotations

import sys

import typer

from comanwalk.cli import analysis, campaign, export, figures, listing, runs, settings, simulate


def _plain_usage_names() -> None:
    """Name a required argument bare in the usage lines (``comanwalk export [OPTIONS]
    RUN_DIR``), as POSIX usage and Click write it: this Typer version writes ``{RUN_DIR}``,
    which in Click's own usage means a choice of values. An optional one stays in brackets."""
    from typer.core import TyperArgument

    def usage_name(self) -> str:
        name = self.display_name_raw if self.required else f"[{self.display_name_raw}]"
        return name + ("..." if self.nargs != 1 else "")

    if hasattr(TyperArgument, "_usage_display_name"):
        TyperArgument._usage_display_name = usage_name


_plain_usage_names()

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    # Help texts are printed as written: rich markup would take the units in brackets
    # ("[m/s]") for style tags and drop them.
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Find stable walking gaits for the compliant humanoid COMAN by global policy search "
    "(RLPF) in a PyBullet simulation (Dallali et al. 2012).",
)


def _print_version(value: bool) -> None:
    if value:
        from comanwalk import __version__

        typer.echo(f"comanwalk {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_print_version,
        is_eager=True,
        help="Print the version and exit.",
    ),
) -> None:
    """comanwalk: stable walking gaits for COMAN by RLPF in PyBullet."""


#: Each command's line in ``comanwalk -h``. Click would cut the docstring's first sentence at
#: the first full stop, which is inside "(Fig. 6)" for some; written out so that every line
#: says what the command does (``tests/cli/test_conventions.py`` checks every command has one).
SHORT_HELP = {
    "simulate": "Simulate one trial: a gait, standing, or a logged trial of a run.",
    "learn": "Learn walking gaits for a desired speed with RLPF (paper §4–§5).",
    "grid": "Simulate a dense grid over the gait box (the ground truth).",
    "verify": "Walk a run's best stable gaits again with more steps.",
    "compare": "Compare RLPF with baseline optimizers on the same budget.",
    "sweep": "Learn gaits at several speeds, one run each (a gait map).",
    "runs": "List the runs under a directory.",
    "plot": "Draw a run's figures from its store (Figs. 7-10).",
    "snapshots": "Re-simulate a gait and draw frames of it (Fig. 6).",
    "pattern": "Draw the planned CoM and ZMP of a gait (Fig. 4).",
    "report": "Rank a run's walking gaits by cost of transport.",
    "sensitivity": "How far each gait parameter can move before the robot falls.",
    "robustness": "Re-simulate a run's stable gaits under model changes.",
    "stride": "The stride map of a run's gaits and its Floquet multipliers.",
    "export": "Export a logged gait's joint references or a run's trials.",
    "campaign": "Run a campaign of the committed results (make reproduce, beyond, …).",
}

for _module in (simulate, runs, listing, figures, analysis, export, campaign):
    for _name, _command in _module.COMMANDS.items():
        app.command(_name, short_help=SHORT_HELP[_name])(_command)
for _name, _group in settings.GROUPS.items():
    app.add_typer(_group, name=_name)


#: Typer's value-conversion messages (pydantic's words) → what the value should have been.
_KINDS = {
    "Input should be a valid number": "a number",
    "Input should be a valid integer": "a whole number",
    "Input should be a valid boolean": "true or false",
}


def _plain(exc, argv: list[str]) -> str | None:
    """``--speed: 'abc' is not a number`` for a value Typer could not convert (its own
    message names no value and speaks of "Input" and "string"), else None."""
    text = exc.format_message()
    kind = next((k for phrase, k in _KINDS.items() if phrase in text), None)
    param = getattr(exc, "param", None)
    if kind is None or param is None or not getattr(param, "opts", None):
        return None
    flags = list(param.opts) + list(getattr(param, "secondary_opts", []))
    value = None
    for i, arg in enumerate(argv):
        if arg in flags and i + 1 < len(argv):
            value = argv[i + 1]
        elif any(arg.startswith(f + "=") for f in flags):
            value = arg.split("=", 1)[1]
    shown = f"{value!r} is" if value is not None else "the value is"
    return f"{flags[0]}: {shown} not {kind}"


def main() -> None:  # the console script
    """Run the app; Click's own usage errors (an unknown flag, a value of the wrong type, a
    missing option, an unreadable file) become one stderr line and exit code 2, like every
    other usage error; SIGTERM is an interrupt (exit 143); a closed output pipe (``| head``)
    ends the command quietly (Click's exit code 1)."""
    from comanwalk.runs.interrupt import install_sigterm_handler, interrupt_code

    # Typer vendors Click; its UsageError (the base of every parsing error) is the base of
    # the exported typer.BadParameter.
    usage_error = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
    install_sigterm_handler()
    try:
        rc = app(standalone_mode=False)
    except usage_error as exc:
        message = _plain(exc, sys.argv[1:]) or " ".join(exc.format_message().split())
        typer.echo(f"comanwalk: error: {message}", err=True)
        sys.exit(2)
    except typer.Abort:  # Ctrl-C at a prompt
        sys.exit(interrupt_code(None))
    except KeyboardInterrupt as exc:  # pragma: no cover - an interrupt outside a command's own
        sys.exit(interrupt_code(exc))

    if rc == 130:  # Typer returns 130 for any interrupt that left a command: name it right
        rc = interrupt_code(None)
    sys.exit(rc if isinstance(rc, int) else 0)
