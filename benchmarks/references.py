"""The references of ``sensiservo bench``, measured in the same run as our figures: ViSP's IBVS
step (the harness ``visp/visp_ibvs_bench.cpp`` beside this file, built against the installed ViSP
by :func:`sensiservo.eval.visp.visp_binary`) and, when installed, Peter Corke's Machine Vision
Toolbox (``bench_mvtb.py`` beside this file). Not installed with the package: ``sensiservo
bench`` loads this file from the checkout (``--benchmarks DIR``, default ``./benchmarks``).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
from pathlib import Path

import numpy as np

from sensiservo.eval import speed
from sensiservo.eval.visp import visp_binary

HERE = Path(__file__).resolve().parent  # this file is the repository's, not the package's
HARNESS = HERE / "visp" / "visp_ibvs_bench.cpp"

__all__ = ["HARNESS", "visp_reference", "ViSPHarness", "paired_steps", "mvtb_reference"]


def visp_reference(calls: int = 2000, repeats: int = 9, scene: np.ndarray | None = None, harness: Path = HARNESS) -> dict:
    """ViSP's 4-point IBVS step (``vpServo::computeControlLaw``, eye-in-hand, current
    interaction matrix at the true depths) timed now: the median over ``repeats`` blocks of the
    mean of ``calls`` calls, as ``speed.law_steps`` times ours. ``scene`` (default
    ``speed.visp_scene()``): ``(8, 3)`` rows ``x, y, Z``, current then desired. Returns
    ``visp_ibvs_step_us`` (None when ViSP cannot be built here, with ``visp_note`` saying why),
    ``visp_version`` and ViSP's ``visp_velocity`` (gain 0.5) for that scene."""
    exe, version = visp_binary(harness)
    if exe is None:
        return {"visp_ibvs_step_us": None, "visp_version": None, "visp_note": version}
    xyz = speed.visp_scene() if scene is None else np.asarray(scene, dtype=float)
    r = subprocess.run([str(exe), str(int(calls)), str(int(repeats))], input=" ".join(f"{v:.17g}" for v in xyz.ravel()), capture_output=True, text=True, check=True)
    out = json.loads(r.stdout)
    return {"visp_ibvs_step_us": float(out["visp_ibvs_step_us"]), "visp_version": out["visp_version"], "visp_velocity": out["velocity"]}


class ViSPHarness:
    """ViSP's IBVS step in one long-lived process (``visp_ibvs_bench --serve``): each
    :meth:`block` asks it to time one block of ``calls`` calls of ``vpServo::computeControlLaw``
    on the task it built once, and returns the mean time per call (us). So ViSP is timed warm
    -- its process, task, caches and branch predictors live across the blocks -- exactly as our
    steps are timed in this process. A context manager; ``version`` and ``velocity`` (ViSP's
    twist for the scene, gain 0.5) are read when it starts. ``RuntimeError`` if the program
    fails; :func:`visp_binary` says when it cannot be built."""

    def __init__(self, exe: Path, scene: np.ndarray | None = None):
        xyz = speed.visp_scene() if scene is None else np.asarray(scene, dtype=float)
        self._p = subprocess.Popen([str(exe), "--serve"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1)
        first = self._ask(" ".join(f"{v:.17g}" for v in xyz.ravel()))
        head = json.loads(first)
        self.version, self.velocity = head["visp_version"], head["velocity"]

    def _ask(self, line: str) -> str:
        try:
            self._p.stdin.write(line + "\n")
            self._p.stdin.flush()
            answer = self._p.stdout.readline()
        except BrokenPipeError:
            answer = ""
        if not answer:
            why = self._p.stderr.read()[-500:]
            self.close()
            raise RuntimeError(f"the ViSP harness stopped (exit {self._p.returncode}): {why}")
        return answer

    def block(self, calls: int) -> float:
        """The mean time (us) of one call over a block of ``calls`` calls, timed inside ViSP's process."""
        return float(self._ask(str(int(calls))))

    def close(self) -> None:
        if self._p.stdin.closed:
            return
        try:
            if self._p.poll() is None:
                self._p.stdin.write("quit\n")
            self._p.stdin.close()  # (closed even if its flush fails)
        except BrokenPipeError:  # it has gone already
            pass
        self._p.wait(timeout=10)
        for stream in (self._p.stdout, self._p.stderr):
            stream.close()

    def __enter__(self) -> "ViSPHarness":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def paired_steps(rounds: int = 15, calls: int = 1000, n_scenes: int = 10_000, warmup: int = 3, harness: Path = HARNESS) -> dict:
    """Our single-scene and batched steps and ViSP's, timed in ``rounds`` short alternating
    rounds in one run. ViSP runs in one long-lived process (:class:`ViSPHarness`), so both
    sides are timed warm: first ``warmup`` blocks of ``calls`` calls of each single step, ours
    and ViSP's alike (and ``warmup`` batches of each batched law), then each round times one
    block of ``calls`` calls of each of our single steps, one batch of ``n_scenes`` of each
    batched law and one block of ``calls`` calls of ViSP's -- ours first in even rounds, ViSP
    first in odd ones, so neither side always runs after the other. The machine's speed drifts
    by 2x within seconds, so a ratio is taken within each round (``visp_ratio_*`` = ViSP's time
    / ours, the median over the rounds) and every time is the median over the rounds. The NumPy
    references are timed once, after."""
    laws, batched = speed.law_calls(), speed.batched_calls(n_scenes)
    fast = {k: v for k, v in laws.items() if not k.endswith("_reference")}
    exe, version = visp_binary(harness)
    note = None if exe is not None else version
    visp = None
    if exe is not None:
        try:
            visp = ViSPHarness(exe)
        except (RuntimeError, OSError, ValueError) as e:  # ViSP is there but the harness fails: say so
            note = f"the ViSP harness failed: {e}"[-500:]
    try:
        for _ in range(warmup):  # compilation, caches; the same blocks on both sides
            for fn, _ in fast.values():
                speed.block_time(fn, calls)
            for fn in batched.values():
                fn()
            if visp is not None:
                visp.block(calls)
        rows = []
        for k in range(rounds):
            r = {}
            if visp is not None and k % 2:
                r["visp_ibvs_step_us"] = visp.block(calls)
            r.update({name: 1e6 * speed.block_time(fn, calls) for name, (fn, _) in fast.items()})
            r.update({name: 1e6 * speed.block_time(fn, 1) / n_scenes for name, fn in batched.items()})
            if visp is not None and not k % 2:
                r["visp_ibvs_step_us"] = visp.block(calls)
            rows.append(r)
    finally:
        if visp is not None:
            visp.close()
    out = {key: float(np.median([r[key] for r in rows])) for key in rows[0]}
    out.update({k: 1e6 * speed.per_call(fn, max(200, calls // div), 3) for k, (fn, div) in laws.items() if k.endswith("_reference")})
    out.setdefault("visp_ibvs_step_us", None)
    out["visp_version"] = visp.version if visp is not None else None
    if visp is not None:
        out["visp_velocity"] = visp.velocity
        for mine, name in (("proposed_step_us", "proposed"), ("ibvs_step_us", "ibvs"), ("batched_scene_step_us", "batched"), ("batched_ibvs_scene_step_us", "batched_ibvs")):
            out[f"visp_ratio_{name}"] = float(np.median([r["visp_ibvs_step_us"] / r[mine] for r in rows]))
    else:
        out["visp_note"] = note
    out.update(paired_rounds=rounds, paired_warmup_blocks=warmup, paired_calls=calls)
    return out


def mvtb_reference() -> dict | None:
    """MVTB's IBVS step measured now, if MVTB is installed (``pip install --no-deps
    machinevision-toolbox-python``); else None. MVTB is never a dependency."""
    spec = importlib.util.spec_from_file_location("bench_mvtb", HERE / "bench_mvtb.py")  # a sibling file: benchmarks/ is no package
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.measure()
