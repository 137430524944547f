"""Commands that read a run and compute from it: report, export, sensitivity, robustness."""

from __future__ import annotations

from comanwalk.analysis.export import export_command
from comanwalk.analysis.report import report_command
from comanwalk.analysis.robustness import robustness_command
from comanwalk.analysis.sensitivity import sensitivity_command
from comanwalk.cli.common import guard

COMMANDS = {
    "report": guard(report_command),
    "export": guard(export_command),
    "sensitivity": guard(sensitivity_command),
    "robustness": guard(robustness_command),
}
