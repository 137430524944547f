"""``comanwalk campaign NAME [--resume] [--only STEP,…] [--list]``: run one of the campaigns
that make the committed results (:mod:`comanwalk.runs.campaigns`, where they are declared as
data). Thin: parse, call :func:`comanwalk.runs.campaigns.run`, exit with its code.
"""

from __future__ import annotations

import typer

from comanwalk.cli.common import guard

__all__ = ["COMMANDS", "campaign_command"]


def campaign_command(
    name: str | None = typer.Argument(
        None, metavar="NAME", help="The campaign: reproduce, beyond, servos or steady."
    ),
    resume: bool = typer.Option(
        False, "--resume", help="Complete the campaign: skip its complete steps, run the rest."
    ),
    only: str | None = typer.Option(
        None, "--only", metavar="STEP[,STEP…]", help="Run these steps only, each resuming."
    ),
    show: bool = typer.Option(
        False, "--list", help="List the campaigns, or NAME's steps and their state; run nothing."
    ),
):
    """Run a campaign of the committed results (§5, beyond the paper, the servo study, the
    steady gaits): its commands in order, each resumable; a finished one does nothing."""
    from comanwalk.runs import campaigns

    if name is None:
        if not show:
            raise campaigns.CampaignError(
                f"name a campaign: {', '.join(campaigns.CAMPAIGNS)} (--list describes them)"
            )
        for c in campaigns.CAMPAIGNS.values():
            typer.echo(f"{c.name:10s} {len(c.steps):3d} steps  {c.about}")
        return
    c = campaigns.campaign(name)
    if show:
        typer.echo(f"campaign {c.name}: {c.about}")
        if c.reads:
            typer.echo(f"  reads the stores of: {', '.join(c.reads)}")
        for step, state in campaigns.status(c):
            kind = " (derived)" if step.derived else ""
            typer.echo(f"  {state:9s} {step.name}{kind}: {step.shown()}")
        return
    steps = [s.strip() for s in only.split(",") if s.strip()] if only else []
    rc = campaigns.run(name, resume=resume or bool(steps), only=steps)
    if rc:
        raise typer.Exit(rc)


COMMANDS = {"campaign": guard(campaign_command)}
