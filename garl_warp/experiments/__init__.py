"""The paper's experiments (Tables II-IV, Figs. 3-7): plans of training runs, a resumable
runner, tidy results with intervals over seeds, and a report beside the published values."""

from .plan import EXPERIMENTS, PRESETS, Plan, RunSpec, build_plan
from .report import write_report
from .runner import collect_results, run_plan

__all__ = ["EXPERIMENTS", "PRESETS", "Plan", "RunSpec", "build_plan", "collect_results",
           "run_plan", "write_report"]
