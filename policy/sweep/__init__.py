"""Sweeps: jobs (algorithm x seed x task, or episode x seed) run in process or fanned out on Ray, resumable."""

from policy.sweep.job import Job, attempts, execute
from policy.sweep.options import add_sweep_arguments, sweep_options
from policy.sweep.runner import SweepOptions, SweepResult, run_sweep

__all__ = [
    "Job",
    "SweepOptions",
    "SweepResult",
    "add_sweep_arguments",
    "attempts",
    "execute",
    "run_sweep",
    "sweep_options",
]
