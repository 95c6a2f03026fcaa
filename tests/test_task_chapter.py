"""The task chapters' helper (vfilc.book.task_chapter), on small synthetic results tables.

A linear plant f_res = s f_ref + b run through equation 1 gives VFILC trials like the
protocol's, one non-VFIL attempt per trial beside them; no simulation, no model.  And the
three task chapters share their code: what differs is the task's name and the cells only
one task has.
"""

from __future__ import annotations

import math
import re

import matplotlib
import nbformat
import numpy as np
import pandas as pd
import pytest

from vfilc.book.checks import PAPER_FIGURES, caption_number_problems
from vfilc.book.paper import compare, fmt_with_interval, paper_results
from vfilc.book.plots import point_counts
from vfilc.book.task_chapter import (
    GRID_FIGURES,
    TaskChapter,
    grasp_failures,
    spillage_figure,
    spillage_per_trial,
    spillage_summary,
    task_chapter,
    trainings_against_the_paper,
    trainings_failures,
)
from vfilc.core.config import GAIN_SETS, TASKS, ConfigError, check_profile
from vfilc.ilc.law import run_ilc
from vfilc.runs.experiment import ilc_violations

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

CHAPTERS = {"wiping": "06_wiping", "mixing": "07_mixing", "shaking": "08_shaking"}


def _table(task: str, trials: int = 2, n_iter: int = 3, slope: float = 0.7) -> pd.DataFrame:
    """A results table of ``task``'s settings: VFILC on a linear plant, non-VFIL one attempt."""
    spec = TASKS[task]
    rows = []
    for f_cmd in spec.trial_freqs:
        for cond in spec.conditions:
            for g in spec.gain_sets:
                gains = GAIN_SETS[g]
                for trial in range(trials):
                    rng = np.random.default_rng([trial, len(g), len(cond)])

                    def plant(f_ref, i, a, rng=rng, f_cmd=f_cmd):
                        return slope * f_ref + f_cmd * (1 - slope * 1.1) + rng.normal(0, 0.01), ""

                    for at in run_ilc(plant, f_cmd, g, n_iter):
                        rows.append({"task": task, "method": "vfilc", "condition": cond,
                                     "f_cmd": f_cmd, "gain_set": g, "kp": gains.kp,
                                     "ki": gains.ki, "kd": gains.kd, "trial": trial,
                                     "n_iterations": n_iter, **at.row()})  # fmt: skip
            for trial in range(trials):
                rows.append({"task": task, "method": "non_vfil", "condition": cond,
                             "f_cmd": f_cmd, "gain_set": "none", "kp": math.nan,
                             "ki": math.nan, "kd": math.nan, "trial": trial,
                             "n_iterations": 1, "attempt": 0, "iteration": 1,
                             "f_ref": f_cmd, "f_res": 0.8 * f_cmd + 0.01 * trial,
                             "success": True, "failure": ""})  # fmt: skip
    t = pd.DataFrame(rows)
    t["complete"] = True
    if task == "mixing":
        t["spillage_g"] = 0.5
    trials = t.groupby(["method", "condition", "f_cmd", "gain_set", "trial"]).ngroups
    t.attrs.update(trials_run=0, trials_reused=int(trials))
    return t


def _chapter(task: str, table: pd.DataFrame | None = None, seconds=None) -> TaskChapter:
    return TaskChapter(task, check_profile("ci"), _table(task) if table is None else table, seconds)


# --- the run's summary, equation 1, attempts and failures ---------------------------------


def test_summary_counts_attempts_trials_and_what_was_reused():
    ch = _chapter("shaking")
    t = ch.table
    trials = 2 * 2 * 2 * 2  # commands x conditions x methods x trials (one gain set)
    first, second = ch.summary().split("\n")
    assert first == f"{len(t)} attempts ({len(t)} successful) in {trials} trials"
    assert second == f"all {trials} trials reused from cache"
    t2 = t.copy()
    t2.attrs.update(trials_run=3, trials_reused=13)
    assert (
        _chapter("shaking", t2, seconds=61.4)
        .summary()
        .endswith("3 trials run in 61 s, 13 reused from cache")
    )


def test_equation_check_finds_a_reference_equation_1_does_not_give():
    ch = _chapter("wiping")
    assert ch.equation_check() == "Every recorded $f^{ref}$ follows equation 1."
    t = ch.table.copy()
    at = t.index[(t.method == "vfilc") & (t.iteration == 2)][0]
    t.loc[at, "f_ref"] += 0.1
    text = _chapter("wiping", t).equation_check()
    assert text.startswith("**Deviations from equation 1:**\n\n* ")
    assert text.count("\n* ") == len(ilc_violations(t)) >= 1


def test_attempts_failures_and_trials_out_of_retries():
    ch = _chapter("mixing")
    assert len(ch.failures()) == 0 and ch.incomplete_trials() == 0
    t = ch.table.copy()
    bad = (t.method == "non_vfil") & (t.f_cmd == 1.0) & (t.condition == "salt")
    t.loc[bad, ["success", "failure"]] = [False, "no_mixing_15s"]
    t.loc[bad & (t.trial == 0), "complete"] = False
    ch = _chapter("mixing", t)
    counts = ch.attempts()
    assert list(counts.columns) == ["attempts", "successes", "success rate (%)"]
    assert counts.index.names == ["method", "f_cmd", "condition"]
    row = counts.loc[("non_vfil", 1.0, "salt")]
    assert (row.attempts, row.successes, row["success rate (%)"]) == (2, 0, 0.0)
    assert counts.loc[("vfilc", 1.0, "salt"), "success rate (%)"] == 100.0
    fails = ch.failures()
    assert fails.index.tolist() == [("non_vfil", 1.0, "salt", "no_mixing_15s")]
    assert fails.attempts.tolist() == [2]
    assert ch.incomplete_trials() == 1
    assert ch.endings_line() == (
        "Trials that stopped before their last iteration: 1 (1 ran out of retries)."
    )
    # a trial whose last attempt is equation 1's non-positive reference did not run out of
    # retries: it was stopped unrun
    t2 = t.copy()
    vf = t2.index[(t2.method == "vfilc") & (t2.trial == 0) & (t2.f_cmd == 1.0)
                  & (t2.condition == "salt") & (t2.gain_set == "basic")]  # fmt: skip
    last = t2.loc[vf].sort_values(["iteration", "attempt"]).index[-1]
    t2.loc[vf, "complete"] = False
    t2.loc[last, ["success", "failure"]] = [False, "reference_not_positive"]
    ch = _chapter("mixing", t2)
    assert ch.incomplete_trials() == 2
    assert ch.endings_line() == (
        "Trials that stopped before their last iteration: 2 (1 ran out of retries, 1 stopped "
        "on a reference that was not positive)."
    )
    assert _chapter("mixing").endings_line() == "Every trial reached its last iteration."


def test_findings_are_the_reports():
    from vfilc.book.report import findings

    ch = _chapter("wiping")
    assert ch.findings() == findings("wiping", ch.table)


# --- the per-iteration figures -----------------------------------------------------------


def test_grid_figures_cite_the_papers_figure_of_their_task():
    for task, figs in GRID_FIGURES.items():
        assert PAPER_FIGURES[figs["f"]].startswith(f"real motion frequencies in the {task}")
        assert PAPER_FIGURES[figs["e"]].startswith(f"absolute frequency errors in the {task}")
    assert set(GRID_FIGURES) == set(TASKS)


@pytest.mark.parametrize("task", sorted(TASKS))
def test_frequency_and_error_figures_have_a_panel_per_command_and_condition(task):
    spec = TASKS[task]
    ch = _chapter(task)
    fig, caption = ch.frequency_figure()
    axes = fig.get_axes()
    assert len(axes) == len(spec.trial_freqs) * len(spec.conditions)
    titles = [ax.get_title() for ax in axes]
    assert titles == [f"{f} Hz, {c}" for f in spec.trial_freqs for c in spec.conditions]
    for ax, f in zip(axes, np.repeat(spec.trial_freqs, len(spec.conditions)), strict=True):
        red = [ln for ln in ax.get_lines() if ln.get_color() == "red" and ln.get_ls() == "--"]
        assert red and all(ln.get_ydata()[0] == f for ln in red)  # the command
        labels = ax.get_legend_handles_labels()[1]
        assert "non-VFIL" in labels and set(spec.gain_sets) <= set(labels)
    plt.close(fig)
    assert caption.startswith(f"Real motion frequency per iteration in the {task} task at ")
    assert caption.endswith(f"Cf. the paper's Fig. {GRID_FIGURES[task]['f']}.")
    assert "the command as the red dashes" in caption
    assert ("one colour per gain set" in caption) == (len(spec.gain_sets) > 1)
    assert f"({ch.non_vfil.trial.nunique()} trials per setting)" in caption
    fig, caption = ch.error_figure()
    assert all(ax.get_ylim()[0] == 0.0 for ax in fig.get_axes())  # an error axis from 0
    # the counts the caption states are written under the panels
    assert fig.get_supxlabel().startswith(f"VFILC: {len(point_counts(ch.vfilc, 'gain_set'))} ")
    assert caption_number_problems(fig, caption) == []
    plt.close(fig)
    assert caption.startswith("Absolute frequency error per iteration")
    assert caption.endswith(f"Cf. the paper's Fig. {GRID_FIGURES[task]['e']}.")
    assert "red dashes" not in caption


def test_a_panel_without_a_successful_vfilc_iteration_says_so():
    t = _table("shaking")
    none = (t.method == "vfilc") & (t.f_cmd == 2.0) & (t.condition == "water25ml")
    t.loc[none, ["success", "failure"]] = [False, "no_shaking_15s"]
    fig, _ = _chapter("shaking", t).frequency_figure()
    assert fig.get_axes()[3].get_title() == "2.0 Hz, water25ml: no successful VFILC iteration"
    plt.close(fig)


def test_the_wiping_caption_reads_as_the_chapter_wrote_it():
    """The caption the wiping chapter had before the helper, from the same counts."""
    ch = _chapter("wiping")
    from vfilc.book.plots import counts_caption

    _, caption = ch.frequency_figure()
    plt.close("all")
    assert caption == (
        "Real motion frequency per iteration in the wiping task at 0.6 and 1.4 Hz (rows) with "
        "h10cm and h15cm (columns), one colour per gain set: VFILC (its first iteration is "
        "plain VFIL) with bars from the lowest to the highest trial, "
        f"{counts_caption(ch.vfilc, 'gain_set')}; the non-VFIL baseline (2 trials per "
        "setting) as the grey dotted line (mean) and band (lowest to highest), the command as "
        "the red dashes. Cf. the paper's Fig. 10."
    )


# --- one trial up close ------------------------------------------------------------------


def test_one_trial_draws_the_first_and_last_attempts_from_the_trajectories(tmp_path):
    t = _table("wiping")
    spec = TASKS["wiping"]
    f_hi, cond = max(spec.trial_freqs), spec.conditions[0]
    folder = tmp_path / "trajectories" / "wiping"
    folder.mkdir(parents=True)
    for method, gain in (("vfilc", "basic"), ("non_vfil", "none")):
        rows = t[(t.method == method) & (t.f_cmd == f_hi) & (t.condition == cond)
                 & (t.trial == 0) & (t.gain_set == gain)]  # fmt: skip
        traj = pd.concat(
            pd.DataFrame(
                {
                    "iteration": r.iteration,
                    "attempt": r.attempt,
                    "t": [0.0, 0.1, 0.2],
                    "follower_j2_q": [0.0, 0.1 * r.iteration, 0.0],
                }
            )  # fmt: skip
            for r in rows.itertuples()
        )
        traj.to_parquet(folder / f"wiping_{method}_{cond}_{f_hi:g}Hz_{gain}_t0.parquet")
    fig, caption = _chapter("wiping", t).one_trial(results_dir=tmp_path)
    (ax,) = fig.get_axes()
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert len(labels) == 3  # VFILC's first and last, the one non-VFIL attempt
    assert labels[0].startswith("vfilc iteration 1 attempt 0: f_res ")
    assert labels[1].startswith("vfilc iteration 3 attempt 0: f_res ")
    assert labels[2] == "non_vfil iteration 1 attempt 0: f_res 1.12 Hz"
    assert ax.get_lines()[1].get_ydata()[1] == pytest.approx(0.3)
    assert ax.get_title() == "1.4 Hz, h10cm" and ax.get_ylabel() == "j2 angle (rad)"
    plt.close(fig)
    assert caption.startswith("The measuring joint j2 in trial 0 at 1.4 Hz with h10cm: ")
    assert caption.endswith("There is no counterpart in the paper.")


# --- what only one task shows ------------------------------------------------------------


def test_spillage_is_summed_per_trial_and_drawn_per_setting():
    t = _table("mixing")
    t.loc[(t.method == "vfilc") & (t.trial == 1), "spillage_g"] = 2.0
    sp = spillage_per_trial(t)
    assert list(sp.columns) == ["method", "condition", "f_cmd", "trial", "spilled per trial (g)"]
    assert len(sp) == 2 * 2 * 2 * 2
    per = sp.set_index(["method", "condition", "f_cmd", "trial"])["spilled per trial (g)"]
    assert per[("vfilc", "salt", 0.5, 1)] == pytest.approx(2.0 * 3)  # three attempts
    assert per[("non_vfil", "salt", 0.5, 1)] == pytest.approx(0.5)
    summary = spillage_summary(sp)
    assert summary.loc[("vfilc", "salt", 0.5), "mean"] == pytest.approx((1.5 + 6.0) / 2)
    assert summary.loc[("vfilc", "salt", 0.5), "max"] == pytest.approx(6.0)
    fig, caption = spillage_figure(sp)
    (ax,) = fig.get_axes()
    ticks = [tk.get_text() for tk in ax.get_xticklabels()]
    assert ticks[0] == "non-VFIL\nsalt\n0.5 Hz" and ticks[-1] == "VFILC\nsalt_sugar\n1 Hz"
    assert len(ticks) == 8 and ax.get_ylim()[0] == 0.0
    assert ax.get_title() == "16 trials" and caption_number_problems(fig, caption) == []
    plt.close(fig)
    assert "16 trials" in caption and "Cf. the paper's Fig. 14" in caption


def test_grasp_failures_count_only_the_grasps():
    t = _table("shaking")
    t.loc[t.index[:3], ["success", "failure"]] = [False, "grasp_failure"]
    t.loc[t.index[3], ["success", "failure"]] = [False, "grasp_lost"]
    t.loc[t.index[4], ["success", "failure"]] = [False, "no_shaking_15s"]
    g = grasp_failures(t)
    assert g.index.names == ["method", "f_cmd", "condition", "failure"]
    assert sorted(g.attempts.tolist()) == [1, 3]
    assert set(g.index.get_level_values("failure")) == {"grasp_failure", "grasp_lost"}
    assert len(grasp_failures(_table("shaking"))) == 0


def test_task_chapter_refuses_a_task_or_profile_before_any_work():
    with pytest.raises(ConfigError, match="unknown task 'stirring'"):
        task_chapter("stirring", "ci")
    with pytest.raises(ConfigError, match="unknown profile 'huge'"):
        task_chapter("wiping", "huge")


# --- the protocol on another training ------------------------------------------------------


def test_trainings_tables_give_every_paper_row_and_command_per_training():
    first = _table("wiping")
    second = _table("wiping", slope=0.4)  # another model: another plant slope
    # one failed attempt of the second training, at 1.4 Hz
    k = second.index[(second.method == "vfilc") & (second.f_cmd == 1.4)][0]
    second.loc[k, ["success", "failure", "f_res"]] = [False, "speed_limit", math.nan]
    tables = {0: first, 1: second}
    cmp = trainings_against_the_paper("wiping", tables)
    n_rows = (paper_results().task == "wiping").sum()
    assert len(cmp) == 2 * n_rows
    assert list(cmp["training seed"][:4]) == [0, 1, 0, 1]  # each paper row, then its trainings
    assert list(cmp.columns) == ["setting", "metric", "paper", "training seed", "ours [95 %]",
                                 "rests on"]  # fmt: skip
    # each training's figure is the one compare gives on its table alone
    row = ("1.4 Hz VFILC basic gains", "error reduction iteration 1 to 10")
    for s, table in tables.items():
        c = compare({"wiping": table}).set_index(["task", "setting", "metric"])
        want = fmt_with_interval(*c.loc[("wiping", *row), ["ours", "ci_low", "ci_high"]], "%")
        got = cmp[(cmp.setting == row[0]) & (cmp.metric == row[1])
                  & (cmp["training seed"] == s)]["ours [95 %]"]  # fmt: skip
        assert got.item() == want
    fails = trainings_failures(tables).set_index(["training seed", "command (Hz)"])
    assert set(fails.index) == {(0, 0.6), (0, 1.4), (1, 0.6), (1, 1.4)}
    assert fails.loc[(0, 1.4), "failed"] == 0 and fails.loc[(1, 1.4), "failed"] == 1
    assert fails.loc[(1, 1.4), "failures by kind"] == "speed_limit 1"
    vf14 = first[(first.method == "vfilc") & (first.f_cmd == 1.4)]
    assert fails.loc[(0, 1.4), "attempts"] == len(vf14)
    n_trials = vf14.groupby(["condition", "gain_set", "trial"]).ngroups
    assert fails.loc[(0, 1.4), "trials"] == n_trials
    assert fails.loc[(0, 1.4), "reached the last iteration"] == n_trials


def test_trainings_need_the_chapters_models_and_a_model_that_names_its_seed(tmp_path):
    with pytest.raises(ConfigError, match="holds no models"):
        _chapter("wiping").trainings()
    from vfilc.runs.protocol import run_protocol_training

    with pytest.raises(ConfigError, match="lacks the 'non_vfil' model"):
        run_protocol_training("wiping", "ci", {"vfilc": "x.pt"})
    import torch

    from vfilc.learning.model import Normalizer, VFILCNet, save_model

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    path = tmp_path / "model.pt"
    save_model(path, VFILCNet(hidden=8, num_layers=1), Normalizer().fit(rng.normal(size=(9, 22))),
               Normalizer().fit(rng.normal(size=(9, 42))), {"epochs_run": 1})  # fmt: skip
    with pytest.raises(ConfigError, match="records no training seed"):
        run_protocol_training("wiping", "ci", {"vfilc": str(path), "non_vfil": str(path)},
                              out_dir=tmp_path)  # fmt: skip
    assert not (tmp_path / "trainings").exists() and not (tmp_path / "trials").exists()


def test_the_protocol_on_another_training_reuses_its_store_and_writes_its_own_table(tmp_path):
    import pandas as pd
    import torch

    from vfilc.core.config import check_profile
    from vfilc.core.parallel import trial_name
    from vfilc.learning.model import Normalizer, VFILCNet, save_model
    from vfilc.runs.protocol import _protocol_stage, run_protocol_training, trials_store

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    models = {}
    for method, meta in (("vfilc", {"schedule_seed": 3}), ("non_vfil", {})):
        path = tmp_path / f"{method}.pt"
        norms = [Normalizer().fit(rng.normal(size=(9, n))) for n in (22, 42)]
        save_model(path, VFILCNet(hidden=8, num_layers=1), *norms, {"epochs_run": 1, **meta})
        models[method] = str(path)
    # every trial of the second training is in the store already: none may run again.  Its
    # trajectories and states have a folder of their own: with the protocol's names, in the
    # protocol's folder, they would overwrite what the chapters' figures and videos read
    own = tmp_path / "trajectories" / "trainings" / "wiping_training3"
    specs, config = _protocol_stage("wiping", check_profile("ci"), models, 0, tmp_path,
                                    traj_dir=own)  # fmt: skip
    protocol, _ = _protocol_stage("wiping", check_profile("ci"), models, 0, tmp_path)
    assert {s.trajectory_dir for s in specs} == {str(own)}
    assert {s.trajectory_dir for s in protocol} == {str(tmp_path / "trajectories" / "wiping")}
    store = trials_store(specs, tmp_path / "trials", "wiping", config)
    for k, spec in enumerate(specs):
        store.save(trial_name(spec), pd.DataFrame({"method": [spec.method], "trial": spec.trial,
                                                   "f_res": 0.5 + k}))  # fmt: skip
    table = run_protocol_training("wiping", "ci", models, out_dir=tmp_path, progress=False)
    assert table.attrs == {"trials_run": 0, "trials_reused": len(specs)}
    assert table["training_seed"].tolist() == [3] * len(specs)
    assert table["f_res"].tolist() == [0.5 + k for k in range(len(specs))]
    written = pd.read_parquet(tmp_path / "trainings" / "wiping_training3.parquet")
    pd.testing.assert_frame_equal(written, table, check_exact=True)
    csv = pd.read_csv(tmp_path / "trainings" / "wiping_training3.csv")
    assert list(csv.columns) == ["method", "trial", "f_res", "training_seed"]
    assert not (tmp_path / "wiping.parquet").exists()  # the chapter's own table is left alone


# --- the three chapters' notebooks share their code ---------------------------------------


def _code(task: str) -> list[str]:
    from vfilc.book.notebook import NOTEBOOKS

    nb = nbformat.read(NOTEBOOKS / f"{CHAPTERS[task]}.ipynb", as_version=4)
    return [c.source for c in nb.cells if c.cell_type == "code"]


def test_the_task_chapters_differ_in_their_task_and_own_cells_only():
    def common(task):
        # a cell only this task has imports what only it uses from the helper
        own = re.compile(r"from vfilc\.book\.task_chapter import (spillage|grasp|trainings)")
        cells = [c for c in _code(task) if not own.search(c)]
        return [c.replace(task, "TASK").replace(CHAPTERS[task][:2], "NN") for c in cells]

    wiping = common("wiping")
    assert any('task_chapter("TASK", profile' in c for c in wiping)
    for task in ("mixing", "shaking"):
        assert common(task) == wiping, task
    assert len(_code("mixing")) == len(wiping) + 2  # spillage: figure and table
    # the protocol on another training: wiping and shaking (mixing's protocol costs most)
    assert len(_code("shaking")) == len(wiping) + 2  # grasp failures, another training
    assert len(_code("wiping")) == len(wiping) + 1
