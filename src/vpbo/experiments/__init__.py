"""The paper's experiments in simulation: Table I, Table II and transfer.

Each experiment is a function that runs (or resumes) everything it needs
into an output directory and writes small JSON/CSV summaries and figures
there; ``examples/reproduce_table1.py``, ``examples/reproduce_table2.py``
and ``examples/transfer.py`` are their command-line front ends, and
``docs/results.md`` reports the published numbers.
"""

from __future__ import annotations

from vpbo.experiments.report import table1_markdown, table2_markdown, table2_seeds_markdown, transfer_markdown
from vpbo.experiments.table1 import OBJECTIVES, Table1Config, run_table1, summarize_table1
from vpbo.experiments.table2 import Table2Config, run_table2, summarize_seeds
from vpbo.experiments.transfer import CONDITIONS, TransferConfig, run_transfer

__all__ = [
    "CONDITIONS", "OBJECTIVES", "Table1Config", "Table2Config", "TransferConfig", "run_table1",
    "run_table2", "run_transfer", "summarize_seeds", "summarize_table1", "table1_markdown", "table2_markdown",
    "table2_seeds_markdown", "transfer_markdown",
]
