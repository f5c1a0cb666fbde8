"""The ViSP pairing of ``sensiservo bench``, alone: our steps against ViSP's, both warm.

    PYTHONPATH=src python benchmarks/bench_visp_pairing.py [--rounds 15] [--calls 1000] [--cold-rounds 9]

Prints (JSON) ``references.paired_steps`` -- the times and the ``visp_ratio_*`` that ``sensiservo
bench`` reports -- and, to show what the long-lived harness changes, ViSP's block of ``--calls``
calls timed in alternating rounds two ways: in the long-lived process (warm, as now) and in a new
process per block (cold: the old pairing, ``visp_reference(calls, repeats=1)``, whose only warm-up
was ``max(10, calls / 5)`` calls inside the new process).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from sensiservo.cli.bench_cmd import load_references
from sensiservo.eval.visp import visp_binary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--calls", type=int, default=1000)
    ap.add_argument("--cold-rounds", type=int, default=9, help="rounds of the warm-versus-cold comparison (0: none)")
    a = ap.parse_args()
    refs = load_references(Path(__file__).resolve().parent)  # references.py beside this file
    out = {"load_average_start": os.getloadavg(), **refs.paired_steps(rounds=a.rounds, calls=a.calls)}
    exe, _ = visp_binary(refs.HARNESS)
    if exe is not None and a.cold_rounds:
        warm, cold = [], []
        with refs.ViSPHarness(exe) as h:
            for _ in range(3):  # the warm-up blocks paired_steps does
                h.block(a.calls)
            for _ in range(a.cold_rounds):
                warm.append(h.block(a.calls))
                cold.append(refs.visp_reference(calls=a.calls, repeats=1)["visp_ibvs_step_us"])
        out["visp_warm_block_us_median"] = float(np.median(warm))
        out["visp_cold_block_us_median"] = float(np.median(cold))
        out["visp_cold_over_warm_median"] = float(np.median(np.array(cold) / np.array(warm)))
    out["load_average_end"] = os.getloadavg()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
