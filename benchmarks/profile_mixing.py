"""Where the mixing scene's ``mj_step`` spends its time, and what may be cut (issue 17, item 4).

Its measurements chose the one cut the package took: the mixing scene now disables MuJoCo's
midphase itself (``MixingEnv._edit``), so ``base`` is that scene and the ``no_midphase`` cut
no longer changes it; the README gives the numbers measured before.

``python benchmarks/profile_mixing.py [--seed 1] [--duration 12] [--reps 5]`` runs one
demonstration (``vfilc.runs.demos.run_demo``) of each condition at 0.5 and 1.0 Hz and
prints, for each:

1. the scene's ``m.opt`` (solver, iterations, tolerance, ls_iterations, cone, noslip,
   jacobian, integrator, ...) and the grains' geom settings (condim, contype/conaffinity,
   margin, gap) with the condim every pair kind's contacts get;
2. **the profile during stirring** (phase ``mix``), per ``mj_step``: contacts (``d.ncon``)
   by pair kind (grain-grain, grain-mortar, grain-pestle, grain-table, pestle-mortar,
   mortar-table, robot/other), constraint rows (``d.nefc``), islands, the CG solver's
   iterations (``d.solver_niter`` summed over the islands; the share of steps at the
   ``m.opt.iterations`` cap) and its last-iteration statistics (``d.solver``: improvement,
   gradient);
3. **MuJoCo's timers** (``d.timer``; the Python bindings record durations, which is
   checked: the step's timer must be non-zero) over a bare replay of the stirring: the
   share of ``mjTIMER_STEP`` spent in broad- and narrow-phase collision, making the
   constraints, the constraint solver and the rest;
4. **the candidate cuts**: each an edit of the compiled ``MjModel`` (never of the
   package), timed as a bare ``mj_step`` replay of the same stirring, interleaved with the
   unchanged scene in the same run; the table gives the time ratio cut / unchanged (median
   over ``--reps`` rounds of the blocks), the mean solver iterations under the cut and
   how far it moves the grains within a block (the largest distance of a grain's centre
   after a block from where the unchanged scene puts it: 0 where the cut's arithmetic is
   the same).

The replay: while the demonstration runs, the scene's full integration state is saved at
the start of every block of ``BLOCK`` steps during stirring, with the inputs
(``mjSTATE_USER``: the servo commands) of every step; a replay restores a block's state
and steps it with the recorded inputs, timing only ``mj_step`` (open loop: the controller
is not in it, so a cut's physics drifts from the recording only within a block).

``python benchmarks/profile_mixing.py --outcomes [--seeds 10] [--duration 12]
[--cuts base,no_midphase,...] [--conditions salt,salt_sugar] [--freqs 0.5,1.0]`` runs, for
every named scene, the demonstrations of the conditions at the frequencies over seeds
1..``--seeds`` (the scenes interleaved run by run, so their wall times are ratios within
one run) and prints spill (g), mixing detected (the verdict is not ``no_mixing_15s``),
f_res (Hz), the mean grain force on the pestle and the wall time ratio to the unchanged
scene; ``--csv PATH`` writes every row.  The grains are chaotic: any change of the
solver's path (even the tighter ``tol1e-9``, a control rather than a cut) moves a seed's
spill, so a cut is judged by the distribution over the seeds against that control, and
exactly (every figure equal) where its physics is the same.  One core only; timings are
only meaningful as ratios within one run.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable
from contextlib import contextmanager

import mujoco
import numpy as np
import pandas as pd

import vfilc.runs.demos as demos
from vfilc.sim.tasks import TaskEnv

BLOCK = 100  #: steps per replay block (0.2 s)
EVERY = 250  #: a block starts every this many stirring steps
KINDS = ("grain-grain", "grain-mortar", "grain-pestle", "grain-table", "pestle-mortar",
         "mortar-table", "robot/other")  # fmt: skip
_OTHER, _GRAIN, _MORTAR, _PESTLE, _TABLE = range(5)
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_USER = mujoco.mjtState.mjSTATE_USER
T = mujoco.mjtTimer


# --- the cuts: each edits a compiled MjModel in place -------------------------------------
def _opt(**kw: object) -> Callable[[mujoco.MjModel, TaskEnv], None]:
    def edit(m: mujoco.MjModel, env: TaskEnv) -> None:
        for k, v in kw.items():
            setattr(m.opt, k, v)

    return edit


def _disable(bit: int) -> Callable[[mujoco.MjModel, TaskEnv], None]:
    def edit(m: mujoco.MjModel, env: TaskEnv) -> None:
        m.opt.disableflags |= int(bit)

    return edit


def _enable(bit: int) -> Callable[[mujoco.MjModel, TaskEnv], None]:
    def edit(m: mujoco.MjModel, env: TaskEnv) -> None:
        m.opt.enableflags |= int(bit)

    return edit


def _leader_off_grains(m: mujoco.MjModel, env: TaskEnv) -> None:
    """Collision filtering: the leader arm stands 0.6 m from the mortar and can never touch
    a grain, the pestle or the mortar; give its geoms a bit of their own (contype 2,
    conaffinity 0), which the floor (contype 1, conaffinity 1) still meets and the grains
    (contype 1, conaffinity 1) no longer do."""
    leader = [b for b in range(m.nbody) if m.body(b).name.startswith("leader_")]
    for g in range(m.ngeom):
        if int(m.geom_bodyid[g]) in leader and m.geom_contype[g]:
            m.geom_contype[g] = 2
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    m.geom_conaffinity[floor] |= 2


def _chain(*edits: Callable) -> Callable[[mujoco.MjModel, TaskEnv], None]:
    def edit(m: mujoco.MjModel, env: TaskEnv) -> None:
        for e in edits:
            e(m, env)

    return edit


DS = mujoco.mjtDisableBit
CUTS: dict[str, Callable[[mujoco.MjModel, TaskEnv], None]] = {
    "base": _opt(),
    # a control, not a cut: a tighter tolerance (no less accurate), to see how far any
    # perturbation of the solver moves a seed's outcome (the grains are chaotic)
    "tol1e-9": _opt(tolerance=1e-9),
    "tol1e-6": _opt(tolerance=1e-6),
    "tol1e-5": _opt(tolerance=1e-5),
    "tol1e-4": _opt(tolerance=1e-4),
    "ls5": _opt(ls_iterations=5),
    "ls_tol0.1": _opt(ls_tolerance=0.1),
    "dense": _opt(jacobian=int(mujoco.mjtJacobian.mjJAC_DENSE)),
    "newton": _opt(solver=int(mujoco.mjtSolver.mjSOL_NEWTON)),
    "newton_tol1e-6": _opt(solver=int(mujoco.mjtSolver.mjSOL_NEWTON), tolerance=1e-6),
    "ccd10": _opt(ccd_iterations=10),
    "no_island": _disable(DS.mjDSBL_ISLAND),
    "no_midphase": _disable(DS.mjDSBL_MIDPHASE),
    "no_eulerdamp": _disable(DS.mjDSBL_EULERDAMP),
    "leader_filter": _leader_off_grains,
    "sleep": _enable(mujoco.mjtEnableBit.mjENBL_SLEEP),
}
CUTS["tol1e-6+filter"] = _chain(CUTS["tol1e-6"], _leader_off_grains)
CUTS["no_midphase+tol1e-5"] = _chain(CUTS["no_midphase"], CUTS["tol1e-5"])
CUTS["no_midphase+tol1e-4"] = _chain(CUTS["no_midphase"], CUTS["tol1e-4"])


# --- the scene ---------------------------------------------------------------------------
def geom_kinds(env: TaskEnv) -> np.ndarray:
    """Kind code of every geom: grain, mortar, pestle, table, or other (the arms)."""
    m = env.model
    kind = np.full(m.ngeom, _OTHER, dtype=np.int64)
    kind[sorted(env._grain_geoms)] = _GRAIN
    kind[[env._gid(n) for n in env._mortar_geoms()]] = _MORTAR
    kind[env._gid("pestle")] = _PESTLE
    kind[env._gid("floor")] = _TABLE
    return kind


def pair_kind(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Index into :data:`KINDS` of contacts between geoms of kinds ``a`` and ``b``."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    out = np.full(a.shape, 6)
    out[(lo == _GRAIN) & (hi == _GRAIN)] = 0
    out[(lo == _GRAIN) & (hi == _MORTAR)] = 1
    out[(lo == _GRAIN) & (hi == _PESTLE)] = 2
    out[(lo == _GRAIN) & (hi == _TABLE)] = 3
    out[(lo == _MORTAR) & (hi == _PESTLE)] = 4
    out[(lo == _MORTAR) & (hi == _TABLE)] = 5
    return out


@contextmanager
def patched_scene(cut: str):
    """``run_demo`` builds its scene with the cut applied to the compiled model."""
    orig = demos.make_task

    def make(*a, **k):
        env = orig(*a, **k)
        CUTS[cut](env.model, env)
        return env

    demos.make_task = make
    try:
        yield
    finally:
        demos.make_task = orig


def print_settings(env: TaskEnv) -> None:
    m = env.model
    o = m.opt
    names = {
        "solver": mujoco.mjtSolver(o.solver).name,
        "iterations": o.iterations,
        "tolerance": o.tolerance,
        "ls_iterations": o.ls_iterations,
        "ls_tolerance": o.ls_tolerance,
        "cone": mujoco.mjtCone(o.cone).name,
        "noslip_iterations": o.noslip_iterations,
        "jacobian": mujoco.mjtJacobian(o.jacobian).name,
        "integrator": mujoco.mjtIntegrator(o.integrator).name,
        "timestep": o.timestep,
        "ccd_iterations": o.ccd_iterations,
        "disableflags": o.disableflags,
        "enableflags": o.enableflags,
        "nv": m.nv,
        "ngeom": m.ngeom,
    }
    print("m.opt: " + ", ".join(f"{k}={v}" for k, v in names.items()))
    kind = geom_kinds(env)
    for label, code in (("grain", _GRAIN), ("mortar", _MORTAR), ("pestle", _PESTLE),
                        ("table", _TABLE), ("robot/other", _OTHER)):  # fmt: skip
        g = np.flatnonzero(kind == code)
        col = g[(m.geom_contype[g] | m.geom_conaffinity[g]) != 0]
        if not len(g):
            continue

        def vals(a: np.ndarray, gg: np.ndarray = col) -> str:
            return ",".join(str(v) for v in sorted(set(np.round(a[gg], 6).tolist())))

        print(f"  {label}: {len(g)} geoms ({len(col)} colliding), condim {vals(m.geom_condim)}, "
              f"contype {vals(m.geom_contype)}, conaffinity {vals(m.geom_conaffinity)}, "
              f"margin {vals(m.geom_margin)}, gap {vals(m.geom_gap)}, "
              f"solmix {vals(m.geom_solmix)}")  # fmt: skip
    print(f"  explicit pairs: {m.npair}, excludes: {m.nexclude}")


# --- a demonstration with its stirring recorded ------------------------------------------
class Recorder:
    """``on_tick`` probe: per stirring step the contacts by kind, rows, islands, iterations;
    block start states and every step's inputs for the replay."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []
        self.blocks: list[tuple[np.ndarray, np.ndarray]] = []
        self._kind: np.ndarray | None = None
        self._prev: np.ndarray | None = None
        self._n = 0
        self._inputs: list[np.ndarray] = []
        self._start: np.ndarray | None = None
        self.condim: dict[str, set[int]] = {k: set() for k in KINDS}

    def __call__(self, env: TaskEnv, t: float, phase: str) -> None:
        m, d = env.model, env.data
        if self._kind is None:
            self._kind = geom_kinds(env)
            self.maxiter = m.opt.iterations
        if phase == "mix":
            n = d.ncon
            geom = d.contact.geom[:n]
            pk = pair_kind(self._kind[geom[:, 0]], self._kind[geom[:, 1]])
            counts = np.bincount(pk, minlength=len(KINDS))
            for k in np.unique(pk):
                self.condim[KINDS[k]].update(np.unique(d.contact.dim[:n][pk == k]).tolist())
            ni = max(int(d.nisland), 1)
            it = d.solver_niter[:ni]
            st = d.solver[max(int(it[0]) - 1, 0)]
            self.rows.append((*counts, n, d.nefc, int(d.nisland), int(it.sum()), int(it.max()),
                              st.improvement, st.gradient))  # fmt: skip
            # replay: the state before this step is the one saved after the last step
            if self._start is None and self._n % EVERY == 0 and self._prev is not None:
                self._start = self._prev
                self._inputs = []
            if self._start is not None:
                u = np.empty(mujoco.mj_stateSize(m, _USER))
                mujoco.mj_getState(m, d, u, _USER)
                self._inputs.append(u)
                if len(self._inputs) == BLOCK:
                    self.blocks.append((self._start, np.array(self._inputs)))
                    self._start = None
            self._n += 1
        s = np.empty(mujoco.mj_stateSize(m, _STATE))
        mujoco.mj_getState(m, d, s, _STATE)
        self._prev = s

    def frame(self) -> pd.DataFrame:
        cols = [*KINDS, "ncon", "nefc", "nisland", "niter", "niter_max", "improvement",
                "gradient"]  # fmt: skip
        return pd.DataFrame(self.rows, columns=cols)


_TIMERS = {
    "col_broad": T.mjTIMER_COL_BROAD,
    "col_narrow": T.mjTIMER_COL_NARROW,
    "collision": T.mjTIMER_POS_COLLISION,
    "make": T.mjTIMER_POS_MAKE,
    "project": T.mjTIMER_POS_PROJECT,
    "constraint": T.mjTIMER_CONSTRAINT,
    "step": T.mjTIMER_STEP,
}


def replay(m: mujoco.MjModel, d: mujoco.MjData, blocks: list) -> tuple[float, dict, float, list]:
    """Seconds of bare ``mj_step`` over the recorded blocks, the timers' durations over
    those steps alone, the mean solver iterations (summed over islands) and ``qpos`` at
    the end of every block."""
    timers = dict.fromkeys(_TIMERS, 0.0)
    ends = []
    total, iters, n = 0.0, 0, 0
    step = mujoco.mj_step
    for start, inputs in blocks:
        mujoco.mj_setState(m, d, start, _STATE)
        mujoco.mj_forward(m, d)  # derived quantities, as after a step (not counted)
        before = {k: d.timer[v].duration for k, v in _TIMERS.items()}
        for u in inputs:
            mujoco.mj_setState(m, d, u, _USER)
            t0 = time.perf_counter()
            step(m, d)
            total += time.perf_counter() - t0
            iters += int(d.solver_niter[: max(int(d.nisland), 1)].sum())
            n += 1
        for k, v in _TIMERS.items():
            timers[k] += d.timer[v].duration - before[k]
        ends.append(d.qpos.copy())
    return total, timers, iters / max(n, 1), ends


def profile(condition: str, f: float, seed: int, duration: float, reps: int,
            cuts: list[str]) -> None:  # fmt: skip
    rec = Recorder()
    t0 = time.perf_counter()
    run = demos.run_demo("mixing", condition, f, seed=seed, duration_s=duration, on_tick=rec)
    wall = time.perf_counter() - t0
    env = run.env
    s = run.summary
    print(f"\n## {condition}, {f} Hz, seed {seed}, {duration} s: wall {wall:.1f} s, "
          f"spilled {s['spilled_g']:.2f} g, f_res {s['measured_hz']:.3f} Hz, "
          f"failure {s['failure']!r}")  # fmt: skip
    print_settings(env)
    fr = rec.frame()
    print(f"stirring: {len(fr)} steps; per step mean (median, max):")
    for c in fr.columns:
        print(f"  {c:>14}: {fr[c].mean():10.4g} ({fr[c].median():.4g}, {fr[c].max():.4g})")
    at_cap = float((fr["niter_max"] >= rec.maxiter).mean())
    print(f"  steps with an island at the iteration cap ({rec.maxiter}): {at_cap:.1%}")
    print("  contact condim by kind: "
          + ", ".join(f"{k} {sorted(v)}" for k, v in rec.condim.items() if v))  # fmt: skip
    # timers and cuts: a fresh MjData per scene, one model copy per cut
    m0 = env.model
    scenes = {}
    for c in cuts:
        m = copy.copy(m0)
        CUTS[c](m, env)
        scenes[c] = (m, mujoco.MjData(m))
    blocks = rec.blocks
    print(f"replay: {len(blocks)} blocks of {BLOCK} steps")
    for m, d in scenes.values():  # warm up
        replay(m, d, blocks[:1])
    times = {c: [] for c in cuts}
    iters: dict[str, float] = {}
    ends: dict[str, list] = {}
    tm: dict[str, dict] = {}
    for _ in range(reps):
        for c in cuts:
            m, d = scenes[c]
            sec, tmr, it, ends[c] = replay(m, d, blocks)
            times[c].append(sec)
            iters[c] = it
            tm.setdefault(c, {k: 0.0 for k in tmr})
            for k, v in tmr.items():
                tm[c][k] += v
    b = tm["base"]
    if b["step"] <= 0:
        print("  timers: NOT recorded (durations are zero)")
    else:
        rest = b["step"] - b["collision"] - b["make"] - b["project"] - b["constraint"]
        share = {k: f"{v / b['step']:.1%}" for k, v in b.items()}
        nstep = reps * len(blocks) * BLOCK
        print(f"timer shares of mjTIMER_STEP (unchanged scene): collision {share['collision']} "
              f"(broad {share['col_broad']}, narrow {share['col_narrow']}), make constraints "
              f"{share['make']}, project {share['project']}, solver {share['constraint']}, "
              f"rest {rest / b['step']:.1%}; step {1e6 * b['step'] / nstep:.0f} µs by the "
              f"timer, {1e6 * sum(times['base']) / nstep:.0f} µs by perf_counter")  # fmt: skip
    # how far a cut moves the grains within a block: max over blocks and grains of the
    # distance between the grain's centre after the block under the cut and unchanged
    adr = env._grain_qadr[:, None] + np.arange(3)

    def drift(c: str) -> float:
        return max(float(np.linalg.norm(e[adr] - b0[adr], axis=1).max())
                   for e, b0 in zip(ends[c], ends["base"], strict=True))  # fmt: skip

    print(
        "| cut | time ratio (median) | spread (min-max) | solver iterations | solver share "
        "| max grain shift after 0.2 s (mm) |"
    )
    print("|---|---|---|---|---|---|")
    for c in cuts:
        r = [a / bb for a, bb in zip(times[c], times["base"], strict=True)]
        share = tm[c]["constraint"] / tm[c]["step"] if tm[c]["step"] else float("nan")
        print(f"| {c} | {statistics.median(r):.3f} | {min(r):.3f}-{max(r):.3f} | "
              f"{iters[c]:.1f} | {share:.1%} | {1e3 * drift(c):.3g} |", flush=True)  # fmt: skip


def outcomes(cuts: list[str], seeds: int, duration: float, freqs: list[float], conds: list[str],
             csv: str | None) -> None:  # fmt: skip
    rows = []
    for seed in range(1, seeds + 1):
        for cond in conds:
            for f in freqs:
                for c in cuts:
                    with patched_scene(c):
                        t0 = time.perf_counter()
                        r = demos.run_demo("mixing", cond, f, seed=seed, duration_s=duration)
                        wall = time.perf_counter() - t0
                    s = r.summary
                    rows.append({
                        "cut": c, "condition": cond, "f": f, "seed": seed,
                        "spilled_g": s["spilled_g"], "failure": s["failure"],
                        "mixing": s["failure"] != "no_mixing_15s",
                        "f_res": s["measured_hz"], "grain_force_n": s["mean_grain_force_n"],
                        "wall_s": wall,
                    })  # fmt: skip
                    print(rows[-1], flush=True)
    fr = pd.DataFrame(rows)
    if csv:
        fr.to_csv(csv, index=False)
    base = fr[fr.cut == "base"].set_index(["condition", "f", "seed"])
    print(
        "\n| condition | f (Hz) | scene | spilled g mean ± sd [min-max] | mixing detected | "
        "f_res mean ± sd | grain force N | |Δspill| vs base (mean, max) | "
        "|Δf_res| max | wall ratio |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (cond, f), g in fr.groupby(["condition", "f"], sort=False):
        for c in cuts:
            x = g[g.cut == c].set_index(["condition", "f", "seed"])
            b = base.loc[x.index]
            dsp = (x.spilled_g - b.spilled_g).abs()
            dfr = (x.f_res - b.f_res).abs()
            print(f"| {cond} | {f} | {c} | {x.spilled_g.mean():.2f} ± {x.spilled_g.std():.2f} "
                  f"[{x.spilled_g.min():.2f}-{x.spilled_g.max():.2f}] | "
                  f"{int(x.mixing.sum())}/{len(x)} | {x.f_res.mean():.3f} ± {x.f_res.std():.3f} | "
                  f"{x.grain_force_n.mean():.3f} | {dsp.mean():.2f}, {dsp.max():.2f} | "
                  f"{dfr.max():.3f} | {x.wall_s.sum() / b.wall_s.sum():.3f} |")  # fmt: skip
    tot = fr.groupby("cut").wall_s.sum()
    print("\nwall time ratio, all runs: "
          + ", ".join(f"{c} {tot[c] / tot['base']:.3f}" for c in cuts))  # fmt: skip
    fails = fr[fr.failure != ""]
    if len(fails):
        print("failures:\n" + fails[["cut", "condition", "f", "seed", "failure"]].to_string())


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--cuts", default=",".join(CUTS))
    ap.add_argument("--conditions", default="salt,salt_sugar")
    ap.add_argument("--freqs", default="0.5,1.0")
    ap.add_argument("--outcomes", action="store_true")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--csv", default=None)
    a = ap.parse_args(argv)
    cuts = a.cuts.split(",")
    if cuts[0] != "base":
        cuts = ["base", *(c for c in cuts if c != "base")]
    freqs = [float(x) for x in a.freqs.split(",")]
    if a.outcomes:
        outcomes(cuts, a.seeds, a.duration or 12.0, freqs, a.conditions.split(","), a.csv)
        return
    for cond in a.conditions.split(","):
        for f in freqs:
            profile(cond, f, a.seed, a.duration or 12.0, a.reps, cuts)


if __name__ == "__main__":
    main()
