"""vfilc: an executable companion to VFILC (Masuya, Tsuji, Sakaino).

The package is seven layers, one folder each.  Data flow one way, from the robot to the
book, and so do the imports: a module may import its own layer and the layers above it in
this table, never one below (``tests/test_layers.py`` fails the build when one does).

| layer | module | what it holds |
|---|---|---|
| core | vfilc.core.determinism | the CPU-dependent library choices, pinned (imported first) |
| core | vfilc.core.config | every experiment parameter, validated in one place |
| core | vfilc.core.cache | content-keyed stores, code keys, atomic files |
| core | vfilc.core.parallel | worker pools and Dask, sweeps that resume, clean stops |
| ilc | vfilc.ilc.law | the PID-type iterative learning control of equation 1 |
| ilc | vfilc.ilc.frequency | the real motion frequency from peak intervals |
| ilc | vfilc.ilc.stability | the ILC's stability map, predicted and observed convergence |
| ilc | vfilc.ilc.extrapolation | the extrapolation curve over a grid of commands; the local slope |
| ilc | vfilc.ilc.toyplant | a saturating toy plant: the law studied without the robot |
| ilc | vfilc.ilc.sweeps | sweeps of the toy plant |
| sim | vfilc.sim.robot | the MuJoCo CRANE-X7 leader and follower (J3 locked), servos, bus |
| sim | vfilc.sim.control | DOB, RFOB and four-channel bilateral control at 500 Hz |
| sim | vfilc.sim.operator | the simulated human operator holding the leader |
| sim | vfilc.sim.loop | the one episode loop, `run_episode`: the operator or the model as leader |
| sim | vfilc.sim.tasks | a task's scene by name: ``make_task(task, condition, mode, seed)`` |
| sim | vfilc.sim.tasks.trajectory | the hand's kinematics and the operator's phase trajectory |
| sim | vfilc.sim.tasks.kernel | the per-tick task checks, compiled: grasp lock, work, faults |
| sim | vfilc.sim.tasks.scene | what the scenes build with: sensors, object kinds, seeded noise |
| sim | vfilc.sim.tasks.base | what every scene shares: placement, grasp, termination, verdict |
| sim | vfilc.sim.tasks.wiping | the wiping scene: eraser, surface heights, round trips |
| sim | vfilc.sim.tasks.mixing | the mixing scene: free mortar, grains, spill |
| sim | vfilc.sim.tasks.shaking | the shaking scene: test tube, lumped water, speed limit |
| sim | vfilc.sim.rollout | the saved states of one attempt, for its video |
| learning | vfilc.learning.vfil | VFIL resampling and the non-VFIL baseline |
| learning | vfilc.learning.model | the LSTM's layout, normalisation, network and files |
| learning | vfilc.learning.train | training: windows, Adam, checkpoints that resume, plateau rule |
| learning | vfilc.learning.step | the trained model one step at a time (numba, no BLAS) |
| learning | vfilc.learning.training | datasets from the demonstrations, schedules, trained models |
| runs | vfilc.runs.demos | demonstrations by the simulated operator, stored in Parquet |
| runs | vfilc.runs.experiment | autonomous runs: the model's clock and zeroth-order hold; trials |
| runs | vfilc.runs.protocol | the protocol's and the ablation's trials, run once and stored |
| runs | vfilc.runs.baseline | the fair non-VFIL baseline, chosen at the demonstrated frequencies |
| runs | vfilc.runs.beyond | the experiments past the paper: grid, per-cycle ILC, D filter |
| runs | vfilc.runs.budget | training budgets and seeds: held-out loss, plain-VFIL curves |
| runs | vfilc.runs.replay | a recorded demonstration in the model's place: the plant alone |
| runs | vfilc.runs.measures | what a run is judged by: errors, paired reductions, rates, failures |
| runs | vfilc.runs.scaling | the cost of trials as their number grows (the bench) |
| media | vfilc.media.render | offscreen frames of saved states, labelled panels, H.264 clips |
| media | vfilc.media.mp4 | what an MP4 file holds, and whether the book can play it |
| media | vfilc.media.clips | the book's clips: which demonstration and trial each shows |
| book | vfilc.book.report | what a run shows, computed for the chapters' text |
| book | vfilc.book.paper | our numbers beside the paper's, with what each rests on |
| book | vfilc.book.figure_map | each paper figure and number, and where the book reproduces it |
| book | vfilc.book.beyond | what the chapter past the paper shows, computed from its trials |
| book | vfilc.book.stability_map | chapter 10's stability map and the book's two slopes |
| book | vfilc.book.budget | the budget study: which curves rise, whether trainings agree |
| book | vfilc.book.plots | the paper's figure kinds |
| book | vfilc.book.task_chapter | a task chapter's run and its figures, tables and text |
| book | vfilc.book.notebook | the chapters' parameters and their checks |
| book | vfilc.book.checks | figures and outputs of the built chapters, checked |
| book | vfilc.book.videos | videos published beside their pages, and the pages' videos checked |
| book | vfilc.book.tables | tables as the chapters show them: no row numbers, n/a, rounded |
| book | vfilc.book.pages | the built pages checked: scripts once, no machine path, no NaN |
| book | vfilc.book.browser | the built book in headless Chromium: clean consoles, videos play |
| book | vfilc.book.sphinxext | Sphinx hooks: each script once, a default colour mode, alt text |
| book | vfilc.book.reproduce | notebooks through papermill, then the book (the CLI) |
"""

from vfilc.core import determinism as _determinism

# before numpy, torch or numba load: their kernels are pinned to what every AVX2 CPU runs
_determinism.pin()

#: the layers, lowest first: a module imports only its own layer and lower ones
LAYERS: tuple[str, ...] = ("core", "ilc", "sim", "learning", "runs", "media", "book")

__version__ = "0.1.0"
