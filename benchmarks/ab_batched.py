"""The batched proposed step of this tree against the one of a git revision, and ViSP's IBVS
step, timed alternately in one process (the machine may be shared: only interleaved timings
compare), after checking that both kernels give bit-identical results.

    python benchmarks/ab_batched.py --rev REV [--rounds 5]
    python benchmarks/ab_batched.py --rev REV --law ibvs [--rounds 5]

``--law ibvs``: the batched classical IBVS step instead (the old and new kernels solve the same
least squares by different means: their largest relative twist difference is printed instead of
bit-identity), with this tree's batched proposed step timed in the same rounds.

The revision's ``control/kernels`` package is extracted (``git archive``) into a temporary
directory and imported as a separate package, compiled there. Each round times ViSP
(``references.visp_reference``), the old kernel on the scenes of ``speed.batched_steps`` (same
seed, same timing rule: the median of 7 calls on 10,000 scenes), the new kernel through
``speed.batched_steps()`` itself, and ViSP again. Prints one line per round and the medians.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

from sensiservo.cli.bench_cmd import load_references
from sensiservo.control import kernels
from sensiservo.eval import speed

ROOT = Path(__file__).resolve().parents[1]
KERNELS = "src/sensiservo/control/kernels"


def old_kernels(rev: str, where: Path):
    """``control.kernels`` of ``rev`` as the package ``<pkg>.control.kernels``, ``<pkg> =
    sensiservo_<rev>`` holding only it and the ``_jit`` switch it imports (``from ..._jit``)."""
    tar = where / "k.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(tar), rev, KERNELS, "src/sensiservo/_jit.py"], check=True)
    with tarfile.open(tar) as t:
        t.extractall(where, filter="data")
    name = "sensiservo_" + "".join(c if c.isalnum() else "_" for c in rev)
    pkg = where / name
    (where / "src/sensiservo").rename(pkg)
    for init in (pkg / "__init__.py", pkg / "control" / "__init__.py"):
        init.write_text("")  # empty parents: only the kernels and the switch are loaded
    # imported from its folder as packages of their own, beside this tree's (no sys.path change)
    mod = None
    for sub, path in ((name, pkg), (f"{name}.control", pkg / "control"), (f"{name}.control.kernels", pkg / "control" / "kernels")):
        spec = importlib.util.spec_from_file_location(sub, path / "__init__.py", submodule_search_locations=[str(path)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules[sub] = mod  # its relative imports resolve through it
        spec.loader.exec_module(mod)
    return mod


def scenes(n_scenes: int = 10_000):
    """The arguments of ``proposed_step_batch`` that ``bench.batched_steps`` builds."""
    return speed.batched_scenes(n_scenes)


def main() -> None:
    refs = load_references(Path(__file__).resolve().parent)  # references.py beside this file
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rev", required=True, help="git revision whose kernels are the 'old' ones")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--law", choices=("proposed", "ibvs"), default="proposed")
    a = ap.parse_args()
    if a.law == "ibvs":
        return main_ibvs(refs, a)
    with tempfile.TemporaryDirectory() as d:
        old = old_kernels(a.rev, Path(d))
        args = scenes()
        N = args[0].shape[0]
        o1, s1, o2, s2 = np.empty((N, kernels.PROPOSED.size)), np.empty((N, 1)), np.empty((N, kernels.PROPOSED.size)), np.empty((N, 1))
        old.proposed_step_batch(*args, o1, s1)
        kernels.proposed_step_batch(*args, o2, s2)
        print(f"bit-identical results: {np.array_equal(o1, o2, equal_nan=True) and np.array_equal(s1, s2, equal_nan=True)}")
        rows = []
        for r in range(a.rounds):
            v1 = refs.visp_reference()["visp_ibvs_step_us"]
            t_old = 1e6 * speed.per_call(lambda: old.proposed_step_batch(*args, o1, s1), 1, 7) / N
            t_new = speed.batched_steps()["batched_scene_step_us"]
            v2 = refs.visp_reference()["visp_ibvs_step_us"]
            rows.append((v1, v2, t_old, t_new))
            print(f"round {r}: ViSP {v1:.2f} / {v2:.2f} us | old {t_old:.3f} | new {t_new:.3f} us per scene", flush=True)
    x = np.array(rows)
    v, om, nm = float(np.median(x[:, :2])), float(np.median(x[:, 2])), float(np.median(x[:, 3]))
    print(f"medians: ViSP {v:.2f} us (range {x[:, :2].min():.2f}-{x[:, :2].max():.2f}); old {om:.3f} (range {x[:, 2].min():.3f}-{x[:, 2].max():.3f}), "
          f"new {nm:.3f} (range {x[:, 3].min():.3f}-{x[:, 3].max():.3f}) us per scene; new/old speed {om / nm:.2f}x; "
          f"ViSP's throughput: old {v / om:.1f}x, new {v / nm:.1f}x (new at ViSP's fastest: {x[:, :2].min() / nm:.1f}x)")


def main_ibvs(refs, a) -> None:
    from sensiservo.control import ClassicalIBVS  # (only this mode needs it)

    with tempfile.TemporaryDirectory() as d:
        old = old_kernels(a.rev, Path(d))
        args = scenes()
        P, Pd, Zp = args[0], args[2], args[6]
        N = P.shape[0]
        prm = ClassicalIBVS().kernel_params()
        o1, o2 = np.empty((N, kernels.IBVS.size)), np.empty((N, kernels.IBVS.size))
        old.ibvs_step_batch(P, Pd, Zp, *prm, o1)
        kernels.ibvs_step_batch(P, Pd, Zp, *prm, o2)
        t1, t2 = kernels.IBVS.view(o1).twist, kernels.IBVS.view(o2).twist
        rel = np.max(np.abs(t1 - t2).max(axis=1) / np.abs(t1).max(axis=1))
        print(f"statuses equal: {np.array_equal(kernels.IBVS.view(o1).status, kernels.IBVS.view(o2).status)}; largest relative twist difference {rel:.2e}")
        rows = []
        for r in range(a.rounds):
            v1 = refs.visp_reference()["visp_ibvs_step_us"] or np.nan
            t_old = 1e6 * speed.per_call(lambda: old.ibvs_step_batch(P, Pd, Zp, *prm, o1), 1, 7) / N
            new = speed.batched_steps()
            v2 = refs.visp_reference()["visp_ibvs_step_us"] or np.nan
            rows.append((v1, v2, t_old, new["batched_ibvs_scene_step_us"], new["batched_scene_step_us"]))
            print(f"round {r}: ViSP {v1:.2f} / {v2:.2f} us | IBVS old {t_old:.3f} | new {rows[-1][3]:.3f} | proposed {rows[-1][4]:.3f} us per scene", flush=True)
    x = np.array(rows)
    om, nm, pm = (float(np.median(x[:, i])) for i in (2, 3, 4))
    print(f"medians: batched IBVS old {om:.3f}, new {nm:.3f} us per scene (new/old speed {om / nm:.2f}x); batched proposed {pm:.3f}; "
          f"new IBVS / proposed {float(np.median(x[:, 3] / x[:, 4])):.2f} (median of the rounds' ratios); ViSP {float(np.nanmedian(x[:, :2])):.2f} us")


if __name__ == "__main__":
    main()
