"""``flexjoint benchmark``: is fuzzy cascaded PD any good? (docs/benchmark.md).

Every controller — the paper's five, every other registered controller family's (the
classical baselines) and any row added with :func:`register_entry` — is tuned by the same
default tuner with the same budget, then evaluated with its tuned (and, for the paper's
controllers, published) gains on every real-machine scenario of
:mod:`flexjoint.scenarios`, all on common random numbers. The report states where the
paper's controller wins and where it loses, the Monte Carlo statistics (mean, 95 % CVaR,
worst case, failure rate), the probability of local stability over the plant spread, and
what robust tuning buys.

Examples
--------
>>> from flexjoint.benchmark import benchmark_entries
>>> [e.name for e in benchmark_entries()][:2]
['single-pd', 'pd-pd']
"""

from __future__ import annotations

from .entries import BenchmarkEntry, StudyTuning, benchmark_entries, it2_entries, register_entry
from .report import commentary, summary_table
from .runner import (
    OUTPUT_FILES,
    RESULT_KEYS,
    ROBUST_ENTRIES,
    BenchmarkOptions,
    GainSet,
    TuningContext,
    add_benchmark_arguments,
    evaluate,
    run_benchmark,
    run_benchmark_cli,
)

__all__ = [
    "OUTPUT_FILES",
    "RESULT_KEYS",
    "ROBUST_ENTRIES",
    "BenchmarkEntry",
    "BenchmarkOptions",
    "GainSet",
    "StudyTuning",
    "TuningContext",
    "add_benchmark_arguments",
    "benchmark_entries",
    "commentary",
    "evaluate",
    "it2_entries",
    "register_entry",
    "run_benchmark",
    "run_benchmark_cli",
    "summary_table",
]
