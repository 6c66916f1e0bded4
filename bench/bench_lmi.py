"""Benchmark of the LMI-MPC paths and backends: `railmpc bench lmi` with one BLAS thread.

Run: .venv/bin/python bench/bench_lmi.py [--json] [other `railmpc bench lmi` options]
OpenBLAS threads spin on this shared 2-core machine and slow the small dense LMI algebra many-fold,
so the benchmark (like any process running the MPC) sets OPENBLAS_NUM_THREADS=1 before numpy loads.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from railmpc_core.cli.main import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["bench", "lmi", *sys.argv[1:]]))
