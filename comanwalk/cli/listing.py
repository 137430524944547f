"""``comanwalk runs``: the runs stored under a directory, as a table (registered on the app in
:mod:`comanwalk.cli`):

    comanwalk runs [DIR] [--sort KEY [--reverse]] [--filter EXPR ...]
                   [--format table|csv|parquet] [--out-file FILE] [--force]

``--out-file FILE`` writes the listing as csv or parquet (``--format``, else the suffix);
without it ``--format table`` (or ``csv``) prints it. ``--sort KEY`` orders the runs by a
column of the listing or an alias (``date``, ``speed``, ``best``, ``wall``, ``reward``),
``--reverse`` the other way, runs without a value last; ``--filter COLUMN OP VALUE`` (OP
``= != > >= < <= ~``, repeatable: all must hold) keeps the runs it holds for, e.g.
``--filter servo=compensated --filter 'walking>0'`` (quote ``>`` and ``<`` from the shell).
Every output is filtered and sorted alike (:mod:`comanwalk.runs.listing`).

Thin: parse, call :func:`comanwalk.runs.listing.list_runs`, filter and sort
(:func:`~comanwalk.runs.listing.filter_runs`, :func:`~comanwalk.runs.listing.sort_runs`),
print or write. On a terminal the table is drawn by rich; on a pipe or in a file it is plain
aligned text without colours or box lines, one run per line, never wrapped.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from comanwalk.cli.common import from_command_line, guard, out_file_option

__all__ = ["COMMANDS", "runs_command"]

#: The parameter names the library's messages say → the flags.
LISTING_FLAGS = {
    "fmt": "--format",
    "out=FILE": "--out-file FILE",
    "force=True": "--force",
    "sort": "--sort",
    "filter": "--filter",
}


def runs_command(
    ctx: typer.Context,
    root: Path = typer.Argument(
        Path("results"), metavar="DIR", help="Directory to search for runs, recursively."
    ),
    fmt: str = typer.Option(
        "table",
        "--format",
        help="table, csv or parquet (with --out-file: its suffix unless given).",
    ),
    out: Path | None = out_file_option("Write the listing to this file: .csv or .parquet."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out-file."),
    sort: str | None = typer.Option(
        None,
        "--sort",
        metavar="KEY",
        show_default="path order",
        help="Sort by a column of the listing (the csv's header) or an alias: date (started), "
        "speed (speed_mps), best (best_speed_mps), wall (wall_time_s), reward (best_reward). "
        "Runs without a value come last.",
    ),
    reverse: bool = typer.Option(False, "--reverse", help="Sort the other way (descending)."),
    filters: list[str] | None = typer.Option(
        None,
        "--filter",
        metavar="EXPR",
        help="Keep the runs where COLUMN OP VALUE holds, OP one of = != > >= < <= and ~ "
        "(contains, for text); repeat it: all must hold. E.g. servo=compensated, 'walking>0', "
        "path~v0.15, speed=0.05, date>=2026-12-19.",
    ),
):
    """List the runs under DIR (every directory with a run.json, recursively): path, V_d,
    seed, servo, trials done/budget, walking, stable, fell and infeasible counts, best V (the
    achieved speed of the walking trial closest to V_d), wall time and start (UTC); --filter
    and --sort pick and order them."""
    from comanwalk.runs import listing

    kind = listing.listing_format(out, fmt if from_command_line(ctx, "fmt") else None)
    # The expressions and the key are checked before the listing, which reads every run.
    exprs = [listing.parse_filter(e) for e in filters or ()]
    if sort is not None:
        listing.resolve_column(sort, "sort")
    if out is not None:
        listing.check_output(out, force=force)
    df = listing.list_runs(root)
    listed = len(df)
    df = listing.filter_runs(df, exprs)
    if sort is not None or reverse:
        df = listing.sort_runs(df, "path" if sort is None else sort, reverse)
    if out is not None:
        typer.echo(str(listing.write_listing(df, out, kind, force=force)))
    elif kind == "csv":
        typer.echo(listing.listing_csv(df), nl=False)
    else:
        _print_table(df, listing, root, listed, [e.text for e in exprs])


def _print_table(df, listing, root: Path, listed: int, exprs: list[str]) -> None:
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text  # plain text: "[m/s]" or a path is not markup

    if listed == 0:
        typer.echo(f"no runs under {root}")
        return
    if len(df) == 0:
        typer.echo(f"no runs under {root} match {' and '.join(exprs)} (of {_runs(listed)})")
        return
    terminal = sys.stdout.isatty()
    # On a terminal as wide as it is; elsewhere as wide as the rows need, without colour.
    console = (
        Console()
        if terminal
        else Console(width=10_000, color_system=None, highlight=False, force_terminal=False)
    )
    rows = listing.table_rows(df, root)
    widest = [
        max([len(r[k]) for r in rows] + [len(h) for h in head.split("\n")])
        for k, head in enumerate(listing.TABLE_HEADERS)
    ]
    # Columns one space apart; a narrow terminal folds the paths, never a number.
    room = console.width - sum(widest[1:]) - (len(widest) - 1)
    table = Table(
        box=None,
        pad_edge=False,
        padding=(0, 0, 0, 1),
        header_style="bold" if terminal else "",
    )
    for k, head in enumerate(listing.TABLE_HEADERS):
        if k == 0:
            table.add_column(Text(head), overflow="fold", min_width=max(8, min(widest[0], room)))
        else:
            justify = "left" if k == 3 else "right"
            table.add_column(Text(head), justify=justify, no_wrap=True, min_width=widest[k])
    for cells in rows:
        table.add_row(*(Text(c) for c in cells))
    title = f"{_runs(len(df))} under {root}"
    if exprs:
        title = f"{len(df)} of {_runs(listed)} under {root} match {' and '.join(exprs)}"
    errors = [f"unreadable: {r.path}: {r.error}" for r in df.itertuples() if r.error]
    if terminal:
        console.print(Text(title))
        console.print(table, crop=False)
        for line in errors:
            console.print(Text(line), crop=False)
        return
    typer.echo(title)
    with console.capture() as captured:
        console.print(table)
    for line in [*captured.get().splitlines(), *errors]:
        typer.echo(line.rstrip())


def _runs(n: int) -> str:
    return f"{n} run{'s' if n != 1 else ''}"


COMMANDS = {"runs": guard(runs_command, LISTING_FLAGS)}
