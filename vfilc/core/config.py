"""Every experiment parameter of the companion, validated in one place.

The numbers come from the paper's *Experiments and Evaluations* section
(Masuya, Tsuji, Sakaino, VFILC).  Anything a notebook, the Makefile or a
test passes in goes through the ``check_*`` functions here, which refuse a
bad value with a :class:`ConfigError` that names the parameter and what is
allowed, before any work starts.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "CONTROL_HZ",
    "CONTROL_DT",
    "MODEL_HZ",
    "N_OFFSETS",
    "WARMUP_STEPS",
    "EPISODE_S",
    "LEARNED_JOINTS",
    "METHODS",
    "ConfigError",
    "Gains",
    "GAIN_SETS",
    "TaskSpec",
    "TASKS",
    "Profile",
    "PROFILES",
    "check_task",
    "check_method",
    "check_frequency",
    "check_duration",
    "check_gains",
    "check_profile",
    "check_positive_int",
    "check_seed",
    "check_plant",
    "PlantSpec",
    "PLANTS",
    "check_d_filter",
    "D_FILTER_POLE",
    "PER_CYCLE_GAINS",
    "EXTRAPOLATION_GRIDS",
    "BEYOND",
    "check_workers",
    "resolve_device",
    "ROOT",
    "DATA_DIR",
    "VIDEO_FPS",
    "VIDEO_PANEL_SIZE",
    "VIDEO_DEMO_SIZE",
    "VIDEO_SAMPLES",
    "VIDEO_CRF",
    "VIDEO_PRESET",
]

#: Controller and bilateral-control rate (Setup of Robots): 500 Hz.
CONTROL_HZ: int = 500
CONTROL_DT: float = 1.0 / CONTROL_HZ
#: The model's sampling frequency F at the base motion frequency f0.
MODEL_HZ: float = 25.0
#: Temporal offsets used to cut one resampled episode into many (20).
N_OFFSETS: int = 20
#: Length of one autonomous iteration in seconds.
EPISODE_S: float = 15.0
#: Model steps of rest prepended to every training sequence and fed to the model before an
#: autonomous run starts, so that its recurrent state begins every task the same way.
WARMUP_STEPS: int = 25
#: The joints the model sees: J3 is locked, the gripper is the seventh.
LEARNED_JOINTS: tuple[str, ...] = ("j1", "j2", "j4", "j5", "j6", "j7", "grip")
#: The two ways a model is trained and run: VFILC (VFIL in its first iteration) and the
#: non-VFIL baseline.
METHODS: tuple[str, ...] = ("vfilc", "non_vfil")


class ConfigError(ValueError):
    """A parameter was refused before any run started."""


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_frequency(value: object, name: str = "frequency") -> float:
    """Return ``value`` as a float if it is a finite, positive frequency in Hz."""
    if not _is_real(value):
        raise ConfigError(f"{name} must be a number in Hz, got {value!r} ({type(value).__name__})")
    f = float(value)  # type: ignore[arg-type]
    if not math.isfinite(f) or f <= 0.0:
        raise ConfigError(f"{name} must be a finite frequency > 0 Hz, got {value!r}")
    return f


def check_duration(value: object, name: str = "duration_s") -> float:
    """Return ``value`` as a float if it is a finite, positive length of time in seconds."""
    if not _is_real(value):
        raise ConfigError(f"{name} must be a number of seconds, got {value!r}")
    d = float(value)  # type: ignore[arg-type]
    if not (math.isfinite(d) and d > 0.0):
        raise ConfigError(f"{name} must be a finite duration > 0 s, got {value!r}")
    return d


def check_positive_int(value: object, name: str) -> int:
    """Return ``value`` if it is an integer >= 1 (counts of trials, iterations, epochs)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def check_seed(value: object, name: str = "seed") -> int:
    """Return ``value`` if it is a non-negative integer seed."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < 0:
        raise ConfigError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Gains:
    """The ILC gains {Kp, Ki, Kd} of equation 1."""

    kp: float
    ki: float
    kd: float

    def __post_init__(self) -> None:
        for key in ("kp", "ki", "kd"):
            value = getattr(self, key)
            if not _is_real(value) or not math.isfinite(float(value)):
                raise ConfigError(
                    f"gain {key} must be a finite number, got {value!r} ({type(value).__name__})"
                )
            object.__setattr__(self, key, float(value))

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.kp, self.ki, self.kd)


#: The paper's basic wiping gains and the three sets with one gain doubled.
GAIN_SETS: dict[str, Gains] = {
    "basic": Gains(0.25, 0.5, 0.25),
    "large_kp": Gains(0.5, 0.5, 0.25),
    "large_ki": Gains(0.25, 1.0, 0.25),
    "large_kd": Gains(0.25, 0.5, 0.5),
}


def check_gains(value: object, name: str = "gains") -> Gains:
    """Accept a gain-set name, a :class:`Gains`, a mapping with kp/ki/kd or a 3-sequence."""
    if isinstance(value, Gains):
        return value
    if isinstance(value, str):
        if value not in GAIN_SETS:
            raise ConfigError(f"{name}: unknown gain set {value!r}; allowed: {sorted(GAIN_SETS)}")
        return GAIN_SETS[value]
    if isinstance(value, Mapping):
        keys = set(value)
        if keys != {"kp", "ki", "kd"}:
            raise ConfigError(f"{name} must have exactly the keys kp, ki, kd; got {sorted(keys)}")
        return Gains(value["kp"], value["ki"], value["kd"])
    if isinstance(value, Iterable):
        items = list(value)
        if len(items) != 3:
            raise ConfigError(f"{name} must be three numbers (kp, ki, kd), got {len(items)}")
        return Gains(*items)
    raise ConfigError(
        f"{name} must be a gain-set name {sorted(GAIN_SETS)}, a mapping or three numbers; "
        f"got {value!r}"
    )


def check_d_filter(value: object, name: str = "d_filter") -> float | None:
    """Return the pole ``a`` of the ILC's D-term filter: ``None`` (no filter) or 0 <= a < 1.

    ``a = 0`` passes the difference through unchanged; as ``a`` nears 1 the
    filter averages over ever more iterations (see :mod:`vfilc.ilc.law`).
    """
    if value is None:
        return None
    if not _is_real(value):
        raise ConfigError(
            f"{name} must be None (no filter) or a number in [0, 1), got {value!r} "
            f"({type(value).__name__})"
        )
    a = float(value)  # type: ignore[arg-type]
    if not (math.isfinite(a) and 0.0 <= a < 1.0):
        raise ConfigError(f"{name} must be None (no filter) or a pole in [0, 1), got {value!r}")
    return a


#: Pole of the D-term filter the "Beyond the paper" chapter uses (off by default everywhere).
#: 0.6 minimises the largest spectral radius of the large_kd gains over plant slopes 0.6 to 1.0
#: (from the extrapolated to the trained frequency); see vfilc.ilc.law and tests/test_ilc_beyond.py.
D_FILTER_POLE: float = 0.6

#: Default gains of the per-cycle ILC (vfilc.ilc.law.PerCycleILC): a pure integral of 0.5 per cycle.
#: Stable for slope * Ki < 2 / (1 - 2 lag) when the new reference acts on a fraction 1 - lag of
#: the next cycle; the derivation is in PerCycleILC's docstring.
PER_CYCLE_GAINS: Gains = Gains(0.0, 0.5, 0.0)


@dataclass(frozen=True)
class TaskSpec:
    """What the paper fixes for one task."""

    name: str
    f0: float  #: base motion frequency of VFIL (Hz)
    demo_freqs: tuple[float, ...]  #: metronome frequencies of the demonstrations
    demo_conditions: tuple[str, ...]  #: conditions demonstrated
    demos_per_setting: int
    trial_freqs: tuple[float, ...]  #: interpolated and extrapolated commands
    conditions: tuple[str, ...]  #: trial conditions (trained first, then unseen)
    measure_joint: str  #: joint whose peaks give f_res
    failure_criteria: tuple[str, ...]
    gain_sets: tuple[str, ...] = ("basic",)
    extra: Mapping[str, float] = field(default_factory=dict)


TASKS: dict[str, TaskSpec] = {
    "wiping": TaskSpec(
        name="wiping",
        f0=0.6,
        demo_freqs=(0.4, 0.6, 0.8),
        demo_conditions=("h10cm", "h15cm"),
        demos_per_setting=3,
        trial_freqs=(0.6, 1.4),
        conditions=("h10cm", "h15cm"),
        measure_joint="j2",
        failure_criteria=("no_round_trip_15s", "speed_limit"),
        gain_sets=("basic", "large_kp", "large_ki", "large_kd"),
    ),
    "mixing": TaskSpec(
        name="mixing",
        f0=0.5,
        demo_freqs=(0.4, 0.5, 0.6),
        demo_conditions=("salt",),
        demos_per_setting=3,
        trial_freqs=(0.5, 1.0),
        conditions=("salt", "salt_sugar"),
        measure_joint="j4",
        failure_criteria=("no_mixing_15s", "speed_limit"),
        extra={"salt_g": 30.0, "sugar_g": 50.0, "spill_recover_g": 20.0},
    ),
    "shaking": TaskSpec(
        name="shaking",
        f0=1.0,
        demo_freqs=(0.8, 1.0, 1.2),
        demo_conditions=("water10ml",),
        demos_per_setting=3,
        trial_freqs=(1.0, 2.0),
        conditions=("water10ml", "water25ml"),
        measure_joint="j7",
        failure_criteria=("grasp_failure", "no_shaking_15s"),
        extra={"max_demo_s": 100.0},
    ),
}


def check_task(value: object, name: str = "task") -> TaskSpec:
    """Return the :class:`TaskSpec` of a task name, refusing unknown tasks."""
    if not isinstance(value, str) or value not in TASKS:
        raise ConfigError(f"{name}: unknown task {value!r}; allowed: {sorted(TASKS)}")
    return TASKS[value]


def check_method(value: object, name: str = "method") -> str:
    """Return ``value`` if it is one of :data:`METHODS`."""
    if not isinstance(value, str) or value not in METHODS:
        raise ConfigError(f"{name}: unknown method {value!r}; allowed: {list(METHODS)}")
    return value


@dataclass(frozen=True)
class Profile:
    """How much of the protocol a run does: ``full``, ``ci`` or the paper's own ``paper``."""

    name: str
    n_trials: int  #: trials per setting (paper: 5)
    n_iterations: int  #: ILC iterations per VFILC trial (paper: 10)
    epochs: int  #: the most training epochs per model, fewer at a plateau (paper: 5000)
    #: length of the training windows in model steps' seconds; None trains on whole episodes
    window_s: float | None
    max_retries: int  #: failed attempts allowed per iteration before the trial is reported
    demo_s: float  #: length of one demonstration in seconds
    num_layers: int  #: stacked LSTM layers of the trained models
    lr: float = 1e-3  #: Adam's learning rate (paper: 1e-4; see the deviations page)
    #: training windows per batch (paper: 20; ``full``: 2; see the deviations page)
    batch_size: int = 5
    #: where the models train: "cpu", or "auto" for CUDA when a GPU is present, else the CPU
    device: str = "cpu"
    #: stop where the loss levels off (vfilc.learning.train.PlateauStop), within ``epochs``; the
    #: paper's
    #: own schedule runs its epochs to the end
    plateau_stop: bool = True
    #: how the rate runs over the epochs: "constant" (lowered by the plateau stop where it is
    #: on) or "cosine" (vfilc.learning.train.TrainingSchedule.lr_schedule)
    lr_schedule: str = "constant"
    #: label-noise stds (Hz) the non-VFIL model is trained with, one model each; the baseline
    #: is the one with the least error at the demonstrated frequencies (vfilc.runs.baseline)
    baseline_label_noise: tuple[float, ...] = (0.0, 0.1, 0.5)
    #: trials per demonstrated frequency and condition that choose among them
    baseline_trials: int = 2


PROFILES: dict[str, Profile] = {
    # 12 epochs of batches of 2 windows at a constant rate: 4320 updates, as many as the 30
    # epochs of batches of 5 that issue 21's first study chose, at half the training time
    # (README, "How the wiping model depends on its training"). Both training seeds' plain-VFIL
    # curves rose to their first speed-limit failure on both surfaces from 12 epochs on (and
    # stayed so at 18); at 6 and 9 they did not, nor with the same updates in batches of 1,
    # nor at 15 or 30 epochs of a cosine rate.
    "full": Profile(
        "full",
        n_trials=5,
        n_iterations=10,
        epochs=12,
        window_s=12.0,
        max_retries=5,
        demo_s=40.0,
        num_layers=2,
        batch_size=2,
        plateau_stop=False,
    ),
    "ci": Profile(
        "ci",
        n_trials=2,
        n_iterations=4,
        epochs=10,
        window_s=8.0,
        max_retries=3,
        demo_s=20.0,
        num_layers=2,
        baseline_label_noise=(0.0, 0.5),
        baseline_trials=1,
    ),
    # The schedule of the paper's *Setup of Learning Models*: eight LSTM layers, 5000 epochs of
    # whole episodes at a learning rate of 1e-4 in batches of 20, and its trial counts.  Days
    # on two CPU cores, so it trains on a GPU where there is one (see the deviations page).
    "paper": Profile(
        "paper",
        n_trials=5,
        n_iterations=10,
        epochs=5000,
        window_s=None,
        max_retries=5,
        demo_s=40.0,
        num_layers=8,
        lr=1e-4,
        batch_size=20,
        device="auto",
        plateau_stop=False,
    ),
}


def check_profile(value: object, name: str = "profile") -> Profile:
    """Return the :class:`Profile` of a profile name, refusing unknown profiles."""
    if isinstance(value, Profile):
        return value
    if not isinstance(value, str) or value not in PROFILES:
        raise ConfigError(f"{name}: unknown profile {value!r}; allowed: {sorted(PROFILES)}")
    return PROFILES[value]


# --- beyond the paper (issue 13) ---
#: How much each experiment of the chapter runs, per profile: trials and VFILC iterations of
#: the extrapolation curve (trained condition only), trials and iterations of the per-cycle
#: ILC at the extrapolated commands (every condition).  The D-filter rerun takes the
#: protocol's own counts.
BEYOND: dict[str, dict[str, int]] = {
    "full": {"curve_trials": 2, "curve_iterations": 6, "cycle_trials": 3, "cycle_iterations": 4},
    "ci": {"curve_trials": 1, "curve_iterations": 3, "cycle_trials": 1, "cycle_iterations": 2},
    "paper": {"curve_trials": 5, "curve_iterations": 10, "cycle_trials": 5, "cycle_iterations": 10},
}
#: Commands of each task's extrapolation curve (Hz), per profile: from below the slowest
#: demonstration to past where anything works (wiping 0.3-2.0, mixing 0.3-1.4, shaking
#: 0.5-2.6 Hz), the paper's two commands included.  ``ci`` is coarser, and its page says so.
EXTRAPOLATION_GRIDS: dict[str, dict[str, tuple[float, ...]]] = {
    "full": {
        "wiping": (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0),
        "mixing": (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4),
        "shaking": (0.5, 0.7, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2, 2.4, 2.6),
    },
    "ci": {
        "wiping": (0.3, 0.6, 1.0, 1.4, 2.0),
        "mixing": (0.3, 0.5, 0.8, 1.0, 1.4),
        "shaking": (0.5, 1.0, 1.5, 2.0, 2.6),
    },
}
#: the paper's profile sweeps the full profile's grid
EXTRAPOLATION_GRIDS["paper"] = EXTRAPOLATION_GRIDS["full"]

# --- the training-budget study of the learning chapter (issue 21) ---
#: Budgets the study evaluates, as fractions of a profile's epochs: the model of every
#: training is kept after these epochs (``ceil(fraction * epochs)``; a training that its
#: plateau rule ends earlier keeps the ones it reached and its last).
BUDGET_FRACTIONS: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
#: Operator seeds of the held-out demonstrations start here, past every planned one (the
#: plan's demonstration k has seed k), so that no held-out operator is a trained one.
HELD_OUT_SEED0 = 1000
#: Held-out demonstrations per demonstrated setting (condition and frequency).
HELD_OUT_PER_SETTING = 1
#: Training seeds of each task's VFIL model in the study (``TrainingSchedule.seed``: the
#: initial weights, the windows' order and the training noise).  The first is the profile's
#: own, the model every later chapter runs; the others are trained for the study alone, to
#: show whether what one training shows holds for another.
BUDGET_TRAININGS: tuple[int, ...] = (0, 1)


def resolve_device(value: object, name: str = "device") -> str:
    """``"cpu"``, ``"cuda"``, or ``"auto"`` resolved to ``"cuda"`` if torch sees a GPU."""
    if value not in ("cpu", "cuda", "auto"):
        raise ConfigError(f"{name} must be 'cpu', 'cuda' or 'auto', got {value!r}")
    if value == "cpu":
        return "cpu"
    import torch  # only here: config stays light for the notebooks' first cell

    if torch.cuda.is_available():
        return "cuda"
    if value == "cuda":
        raise ConfigError(f"{name} is 'cuda' but torch sees no GPU; use 'auto' or 'cpu'")
    return "cpu"


def check_workers(value: object, name: str = "workers") -> int:
    """Return ``value`` if it is a number of worker processes (an integer >= 1)."""
    return check_positive_int(value, name)


# --- where runs write ------------------------------------------------------
#: the project's root (the folder holding ``vfilc/``)
ROOT: Path = Path(__file__).resolve().parents[2]
#: what runs produce; ``VFILC_DATA`` moves it (tests use a temporary folder)
DATA_DIR: Path = Path(os.environ.get("VFILC_DATA", ROOT / "data"))


# --- robot and control (issue 3) ---
# CRANE-X7 leader/follower under four-channel bilateral control.  Sources (which number
# comes from which: assets/crane_x7/README.md): rt-net/crane_x7_description, the ROBOTIS
# e-manual and longjianquan/imitation_learning_crane_x7's control_params.h, lab code of the
# same lineage as Saigusa et al.  The order of every tuple
# below is LEARNED_JOINTS: j1 j2 j4 j5 j6 j7 grip (J3 is locked).

#: Joint velocity limit of the URDF (46 rpm, the XM430 no-load speed), rad/s.
VELOCITY_LIMIT: float = 4.8171
#: Dynamixel X-series encoder resolution, counts per revolution.
ENCODER_COUNTS: int = 4096
#: Stall torque at 12 V (N·m): XM540-W270 on J2, XM430-W350 on every other axis.
TORQUE_LIMIT: tuple[float, ...] = (4.1, 10.6, 4.1, 4.1, 4.1, 4.1, 4.1)
#: No-load speed of each joint's servo at 12 V (rad/s): XM540-W270 30 rev/min on J2, XM430-W350
#: 46 rev/min elsewhere (ROBOTIS e-manual).  With the stall torque it spans the servo's
#: torque-speed line: the torque it can drive falls linearly from stall at rest to zero here.
SERVO_NO_LOAD_SPEED: tuple[float, ...] = (
    46 * 2 * math.pi / 60,
    30 * 2 * math.pi / 60,
    46 * 2 * math.pi / 60,
    46 * 2 * math.pi / 60,
    46 * 2 * math.pi / 60,
    46 * 2 * math.pi / 60,
    46 * 2 * math.pi / 60,
)


@dataclass(frozen=True)
class PlantSpec:
    """Which of the plant's speed-resisting effects a simulation includes.

    ``servo_limits``: the servos' torque-speed envelope (:class:`vfilc.sim.robot.Servos`);
    ``bus_delay``: the controller reads encoder angles one control period old;
    ``task_friction``: the task objects' contact friction (off: frictionless where the task
    still works without it, see each task's ``frictionless_geoms``).
    """

    name: str
    servo_limits: bool = True
    bus_delay: bool = True
    task_friction: bool = True


#: The full plant (every run but the ablation), the servos alone (torque-speed envelope and bus
#: delay, task objects frictionless) and an ideal plant (none of the three).
PLANTS: dict[str, PlantSpec] = {
    "full": PlantSpec("full"),
    "servo": PlantSpec("servo", servo_limits=True, bus_delay=True, task_friction=False),
    "ideal": PlantSpec("ideal", servo_limits=False, bus_delay=False, task_friction=False),
}


def check_plant(value: object, name: str = "plant") -> PlantSpec:
    """Return the :class:`PlantSpec` of a plant name (or a PlantSpec), refusing others."""
    if isinstance(value, PlantSpec):
        return value
    if not isinstance(value, str) or value not in PLANTS:
        raise ConfigError(f"{name}: unknown plant {value!r}; allowed: {sorted(PLANTS)}")
    return PLANTS[value]


#: Nominal inertia J of the DOB/RFOB and of the position part (kg·m²).
NOMINAL_INERTIA: tuple[float, ...] = (0.012258, 0.11299, 0.04, 0.005676, 0.0066, 0.006281, 0.006891)
#: Viscous friction D of the RFOB (N·m·s/rad).
VISCOUS_FRICTION: tuple[float, ...] = (0.0501, 0.0, 0.0, 0.040, 0.0391, 0.05, 0.021)
#: Position gain Kp (1/s²) and velocity gain Kd (1/s) of the position part J/2·(KpΔθ + KdΔω).
BILATERAL_KP: tuple[float, ...] = (256.0, 196.0, 144.0, 289.0, 324.0, 144.0, 324.0)
BILATERAL_KD: tuple[float, ...] = (40.0, 28.0, 24.0, 34.0, 36.0, 24.0, 36.0)
#: Force gain Kf of the force part Kf/2·(−τ_l − τ_f).
BILATERAL_KF: tuple[float, ...] = (0.70, 0.70, 1.0, 0.80, 1.0, 0.80, 1.0)
#: DOB and RFOB low-pass cutoff g (rad/s).
OBSERVER_CUTOFF: tuple[float, ...] = (15.0, 15.0, 20.0, 20.0, 20.0, 20.0, 20.0)
#: Cutoff of the pseudo-differentiation that turns encoder angles into velocity (rad/s).
#: Not in the sources: chosen here (see assets/crane_x7/README.md).
VELOCITY_CUTOFF: float = 50.0
#: Home posture of the learned joints (rad): the hand above the table in front of the base.
HOME_POSTURE: tuple[float, ...] = (0.0, -0.3, -1.5, 0.0, -1.0, 0.0, 0.3)
#: Std of the follower's starting angles around home in an autonomous run (rad, clipped at
#: 2.5 std): repetitions of a real arm never start from the same encoder counts.
START_JITTER_RAD: float = 0.005


# --- tasks (issue 4) ---
# The three scenes of *Setup of the Wiping/Mixing/Shaking Task*.  Lengths in m, in the
# follower's base frame; masses in g.  What the scenes simplify: book/deviations.md.

#: Top of the fixed wiping surface for each wiping condition (m).
WIPING_SURFACE_TOP: dict[str, float] = {"h10cm": 0.10, "h15cm": 0.15}
#: Coulomb friction between eraser and surface (rubber on a laminate).
ERASER_FRICTION: float = 0.7
#: Band the mean eraser-surface normal force of every wiping demonstration stays in (N).
PRESS_FORCE_BAND_N: tuple[float, float] = (2.0, 15.0)
#: Salt: 48 grains of 0.625 g (30 g); sugar: 32 larger grains of 1.5625 g (50 g).  Dyadic masses
#: make spilled + remaining sum to the initial mass exactly in floating point.
SALT_GRAINS: int = 48
SALT_GRAIN_G: float = 0.625
SUGAR_GRAINS: int = 32
SUGAR_GRAIN_G: float = 1.5625
#: Water in the plugged test tube for each shaking condition (mL = g).
WATER_ML: dict[str, float] = {"water10ml": 10.0, "water25ml": 25.0}
#: Both finger pads must press the object with at least this normal force to hold it (N).
GRASP_MIN_FORCE_N: float = 0.5
#: The grasp lock lets go (the object slips) above this load on it (N).
GRASP_SLIP_N: float = 30.0
#: Sensed gripper angle below which the fingers have closed on nothing (rad).
GRIP_CLOSED_RAD: float = 0.05
#: Tolerance of every demonstration's measured frequency: |f_res − f| <= this · f.
DEMO_FREQ_RTOL: float = 0.05
#: Shaking demonstrations are cut at 100 s, as the paper's training data.
MAX_SHAKING_DEMO_S: float = 100.0
#: The operator squeezes the gripper with this many times the impedance of the other joints
#: (the gripper's Coulomb friction, 0.8 N·m on each arm, would stall a softer squeeze).
OPERATOR_GRIP_SCALE: float = 2.5
#: A round trip, mixing or shaking counts only if the measuring joint swings by at least this
#: much (5-95 % range, rad); encoder dither of a motionless arm has peaks too.
MIN_MOTION_RAD: float = 0.05
#: ... and, in wiping, only a round trip during which the eraser pressed the surface (the work
#: rule's force) for at least this share of its control periods counts as a wipe (issue 21:
#: the eraser in the air is no wipe).  A share, not every period: the press force may drop
#: under the rule's 1 N for a few ticks where the stroke turns.
WORKING_SHARE_MIN: float = 0.5

# --- rollout videos (issue 14, vfilc.media.render) ---
#: States kept for a video per second of a run, and the videos' frame rate.  It divides
#: CONTROL_HZ, so a run keeps the state of every CONTROL_HZ // VIDEO_FPS-th tick (20).
VIDEO_FPS: int = 25
#: One rendered scene of a video, (width, height) in pixels; two side by side make 804.
VIDEO_PANEL_SIZE: tuple[int, int] = (400, 300)
#: A demonstration's one scene of both arms (vfilc.media.render.bilateral_camera), 16:9.
VIDEO_DEMO_SIZE: tuple[int, int] = (640, 360)
#: Multisampling of the offscreen frame: 0 (off).  Software rendering (llvmpipe) takes about
#: 2.5 times as long per frame with 2 or 4 samples (benchmarks/bench_video.py).
VIDEO_SAMPLES: int = 0
#: H.264 constant rate factor (lower: better and larger) and x264 preset.
VIDEO_CRF: int = 20
VIDEO_PRESET: str = "medium"
