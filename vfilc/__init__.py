"""vfilc: an executable companion to VFILC (Masuya, Tsuji, Sakaino).

One module per concept of the paper:

- :mod:`vfilc.determinism` the CPU-dependent library choices, pinned (imported first)
- :mod:`vfilc.config`    every experiment parameter, validated in one place
- :mod:`vfilc.ilc`       the PID-type iterative learning control of equation 1
- :mod:`vfilc.frequency` the real motion frequency from peak intervals
- :mod:`vfilc.vfil`      VFIL resampling and the non-VFIL baseline
- :mod:`vfilc.model`     the LSTM, its normalisation, training and a fast step
- :mod:`vfilc.robot`     the MuJoCo CRANE-X7 leader and follower (J3 locked)
- :mod:`vfilc.control`   DOB, RFOB and four-channel bilateral control at 500 Hz
- :mod:`vfilc.operator`  the simulated human operator holding the leader
- :mod:`vfilc.loop`      the per-tick loop: model step, controller, servos, physics, task checks
- :mod:`vfilc.tasks`     the wiping, mixing and shaking scenes and their failure rules
- :mod:`vfilc.demos`     demonstrations by the simulated operator, stored in Parquet
- :mod:`vfilc.learning`  datasets from the demonstrations, training schedules, the six models
- :mod:`vfilc.experiment` autonomous runs: the model's clock and zeroth-order hold; trials
- :mod:`vfilc.baseline`  the fair non-VFIL baseline, chosen at the demonstrated frequencies
- :mod:`vfilc.beyond`    the experiments past the paper: grid, per-cycle ILC, D filter
- :mod:`vfilc.extrapolation` the extrapolation curve over a grid of commands; the local slope
- :mod:`vfilc.stability` the ILC's stability map, predicted and observed convergence
- :mod:`vfilc.report`    what a run shows, computed for the chapters' text
- :mod:`vfilc.paper`     our numbers beside the paper's, with what each rests on
- :mod:`vfilc.plots`     the paper's figure kinds
- :mod:`vfilc.video`     rollout videos from saved states, and their checks in the book
- :mod:`vfilc.reproduce` notebooks through papermill, then the book
"""

from . import determinism as _determinism

# before numpy, torch or numba load: their kernels are pinned to what every AVX2 CPU runs
_determinism.pin()

__version__ = "0.1.0"
