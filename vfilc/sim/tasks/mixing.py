"""Mixing: grasp the loosely held pestle, place it in the mortar, mix in circles (J4).

The scene, and why each number is what it is (book/deviations.md, "Mixing scene", says the
same for readers):

**The mortar stands free on the table.**  A free body (``mortar_free``) of porcelain: a foot
ring (radius 45 mm, 4 mm high) under a solid bottom, the inner floor 20 mm above the table,
a bowl with a rim 46 mm above the table, 130 mm outer and 108 mm inner diameter.  The
bowl is shallow, as laboratory porcelain mortars are (Heibonsha's *World Encyclopedia*,
"乳鉢", on kotobank.jp: the porcelain and glass mortars of chemistry laboratories are
usually shallow bowls): a flat grinding floor out to 40 mm from the axis that curves up
into the wall with a 14 mm radius, then a vertical wall to the rim, 26 mm of depth above
the floor.  Its mass and inertia are those of that solid of revolution in porcelain of
2.4 g/cm³ (porcelain is 2.1-2.6 g/cm³, Holst Porzellan's *Warenkunde: Dichte*): 0.86 kg,
the centre of mass 18 mm above the table (an estimate from shape and material: the paper
gives no mass for its mortar).
The contact geometry is primitives: the bottom a cylinder, the curve and the wall rings of
12 boxes each, 11 mm thick (MuJoCo collides no concave shape).

**Its table contact.**  Only the foot touches the table, through an explicit contact pair
with friction 0.4 (a ceramic foot on a wooden or laminate bench: published tables put
objects on wood at 0.25-0.5 and on laminate at 0.2-0.4; one value, since MuJoCo has no
separate static coefficient); the rest of the mortar is excluded from the table.  The
pair's time constant is 2 control periods, the stiffest MuJoCo keeps stable: under a
steady push below the friction limit a foot creeps about five times less than with the
default 0.02 s.  A pair keeps its own friction, so the ideal plant (task friction off,
:attr:`FRICTIONLESS_GEOMS`) still has a mortar that stands.  A pestle pushing the mortar
sideways harder than about 3.5 N (0.4 of its weight with the grains) slides it; one that
lifts the rim or jams can tip it.

**Knocked over.**  The mortar has been knocked over once its axis has tilted past the angle
at which its weight stops righting it: tilted about the foot's edge, the centre of mass
passes over that edge at ``atan(foot radius / height of the centre of mass)``, 68° here
(:attr:`topple_angle`, computed from the model).  The task kernel reads the mortar's axis
from a ``framezaxis`` sensor every tick; past the angle the attempt ends as
``mortar_knocked_over`` (:meth:`TaskEnv.check_failure`, and :meth:`TaskEnv.final_failure`
for the episode).  It is a failure of the scene besides the paper's criteria
(``config.TASKS["mixing"].failure_criteria``), listed in :attr:`TICK_FAILURES`.

**Spillage.**  A grain is spilled once its centre is outside the mortar: outside the
cylinder of the outer radius, below the foot, or more than 20 mm above the rim, all in
the mortar's current frame (a slid or tipped mortar carries its grains).  Grains are 48
spheres of 0.625 g (30 g of salt, radius 4 mm, friction 0.5) and, with sugar, 32 of
1.5625 g (50 g, radius 5 mm, friction 0.9), as before.  Salt and sugar crystals are hard,
so the grains' contacts are the hardest MuJoCo keeps stable at this timestep: a time
constant of 2 control periods, critically damped, and an impedance of 0.95-0.99 (MuJoCo's
default 0.02 s and 0.9-0.95 let the pestle press a grain 4-5 mm into the floor, and squeeze
grains through the bowl); a large ``solmix`` makes these the parameters of every contact a
grain has.  The rings of the bowl overlap where they meet, so a grain leaves only over the
rim, when the pestle drives it up the curve and the wall: faster stirring drives grains
higher, and 80 grains (salt and sugar) fill the curve where 48 (salt) do not.

**The table.**  Spilled crystals lie where they land; spheres would roll away like marbles
(one rolling past 3 m ends the run as a simulation fault).  So the table resists rolling
(condim 6, rolling friction 2 mm, half a salt sphere's radius): a spilled sphere stops
within a few centimetres.

**The operator's circle.**  The operator runs the pestle round against the sides of the
mortar, which is how a mortar is worked (the *ckbk* kitchen reference, "Pestle and
mortar"): the hand's circle has a radius of 32 mm ±10 % about where the mortar was placed,
so that the pestle's side (8 mm radius) reaches the curve of the bowl on one side of its
path.  With the 22 mm circle of the earlier, taller mortar the pestle cleared the salt out
of its path within a few turns and then hardly touched it (a mean grain force on the pestle
of 0.002 N at 0.6 Hz; now 0.07-0.14 N with salt).  The operator aims the pestle's end 6 mm
above the floor, as it meant to: it took the pestle to hang at mid-travel of its slide when
the fingers close on it, where it hangs at the lower stop, and so pressed it 6 mm into the
floor.

**Solver.**  CG, 30 iterations (20 let a stir at 0.5 Hz spill 5.9 g of salt and sugar in
10 s), a sparse Jacobian for the ~500 degrees of freedom of grains, and elliptic friction
cones: Coulomb's cone itself, with three rows a contact instead of the pyramid's four, a
fifth to two fifths cheaper here.  The free mortar joins every grain in one constraint
island and the pestle now works the grains, so a bare step costs about 2.2 times the
earlier scene's with salt and 2.5 times with salt and sugar while stirring
(``benchmarks/bench_mixing.py``).
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from vfilc.core.config import (
    SALT_GRAIN_G,
    SALT_GRAINS,
    SUGAR_GRAIN_G,
    SUGAR_GRAINS,
    check_frequency,
    check_seed,
)
from vfilc.sim.tasks.base import (
    _GRIP_OPEN,
    _GRIP_SQUEEZE,
    TaskEnv,
)
from vfilc.sim.tasks.kernel import WORK_INSIDE
from vfilc.sim.tasks.scene import (
    BASE_Y,
    SITE,
    XBODY,
    frame_sensor,
    jitter,
    wobble,
    world,
)
from vfilc.sim.tasks.trajectory import _HOME_POSE, Pose, TaskTrajectory

_MORTAR_X = 0.36
# The mortar, in its own frame (m): origin at the foot's centre on the table, z up.
_R_OUT = 0.065  #: outer radius
_R_IN = 0.054  #: inner radius of the wall
_RIM = 0.046  #: rim above the table
_FLOOR = 0.020  #: inner floor above the table
_FOOT_R = 0.045  #: the foot ring that stands on the table
_FOOT_H = 0.004
_FLAT_R = 0.040  #: the flat grinding floor
_CURVE_R = _R_IN - _FLAT_R  #: radius of the curve from the floor up into the wall (14 mm)
_RING = 12  #: boxes per ring of the bowl's contact geometry
_PORCELAIN = 2400.0  #: kg/m³
_TABLE_MU = 0.4
_TABLE_ROLL = 0.002  #: rolling resistance of the table for grains (m)
_SPILL_ABOVE_RIM = 0.020  #: a grain this far above the rim (m) has left the mortar
_PESTLE_Z0 = 0.060  #: pestle top in link7 at the upper stop
_PESTLE_LEN = 0.087  #: capsule segment; radius 8 mm
_PESTLE_R = 0.008
_PESTLE_TRAVEL = 0.012
_SALT_R = 0.004
_SUGAR_R = 0.005
_MIX_RADIUS = 0.032
_GRAIN_SOLIMP = [0.95, 0.99, 0.001, 0.5, 2.0]
_GRAIN_SOLMIX = 1000.0
#: profile of the bowl's inner surface from the floor's edge to the rim, (r, z): the curve
#: in two straight pieces (0-45° and 45-90° of the arc), then the wall
_PROFILE: tuple[tuple[float, float], ...] = (
    (_FLAT_R, _FLOOR),
    (_FLAT_R + _CURVE_R * math.sin(math.pi / 4), _FLOOR + _CURVE_R * (1 - math.cos(math.pi / 4))),
    (_R_IN, _FLOOR + _CURVE_R),
    (_R_IN, _RIM),
)


def inner_radius(z: float | np.ndarray) -> np.ndarray:
    """Radius of the bowl's inner surface (m) at height ``z`` above the table (the exact
    curve; 0 below the floor): what the mortar's mass and the grains' first places use."""
    z = np.asarray(z, dtype=float)
    u = np.clip(z - _FLOOR, 0.0, _CURVE_R)  # height into the curve
    curve = _FLAT_R + np.sqrt(np.maximum(_CURVE_R**2 - (_CURVE_R - u) ** 2, 0.0))
    return np.where(z < _FLOOR, 0.0, np.where(z - _FLOOR < _CURVE_R, curve, _R_IN))


@functools.cache
def mortar_inertia(n: int = 600) -> tuple[float, float, float, float]:
    """Mass (kg), height of the centre of mass (m) and the two principal moments of inertia
    about it (kg·m², about a horizontal axis and the axis of symmetry) of the mortar as a
    solid of porcelain: foot, bottom, bowl (midpoint rule on an ``n`` × ``n`` grid in r, z)."""
    r = (np.arange(n) + 0.5) * (_R_OUT / n)
    z = (np.arange(n) + 0.5) * (_RIM / n)
    rr, zz = np.meshgrid(r, z)
    solid = np.where(zz < _FOOT_H, rr <= _FOOT_R, rr <= _R_OUT) & (rr >= inner_radius(zz))
    dv = 2.0 * math.pi * rr * (_R_OUT / n) * (_RIM / n) * solid
    mass = _PORCELAIN * float(dv.sum())
    zc = float((dv * zz).sum() / dv.sum())
    i_axis = _PORCELAIN * float((dv * rr**2).sum())
    i_side = _PORCELAIN * float((dv * (rr**2 / 2.0 + (zz - zc) ** 2)).sum())
    return mass, zc, i_side, i_axis


def _ring_box(
    piece: int, thick: float, n: int, k: int
) -> tuple[list[float], list[float], np.ndarray]:
    """Box ``k`` of the ring of ``n`` whose inner face lies on piece ``piece`` of
    :data:`_PROFILE`, at azimuth 2πk/n: (half sizes, centre, quaternion).  Where two pieces
    meet, each box runs on past the joint by the width of the wedge its neighbour leaves
    open behind the inner surface (``thick · tan(bend / 2)``, plus 1 mm), so no grain finds
    a way out between rings; neighbours in a ring overlap by 15 % for the same reason."""
    (r0, z0), (r1, z1) = _PROFILE[piece], _PROFILE[piece + 1]
    ln = math.hypot(r1 - r0, z1 - z0)
    ur, uz = (r1 - r0) / ln, (z1 - z0) / ln
    slope = math.atan2(z1 - z0, r1 - r0)

    def past(other: int) -> float:
        (a0, b0), (a1, b1) = _PROFILE[other], _PROFILE[other + 1]
        bend = abs(math.atan2(b1 - b0, a1 - a0) - slope)
        return thick * math.tan(bend / 2.0) + 0.001

    lo = past(piece - 1) if piece > 0 else 0.0
    hi = past(piece + 1) if piece + 2 < len(_PROFILE) else 0.0
    xr, xz = uz, -ur  # outward normal of the inner face, in the (r, z) plane
    mid = 0.5 * (ln + hi - lo)  # along the piece from (r0, z0)
    rc = r0 + mid * ur + 0.5 * thick * xr
    zc = z0 + mid * uz + 0.5 * thick * xz
    a = 2.0 * math.pi * k / n
    ca, sa = math.cos(a), math.sin(a)
    # columns: x (outward normal), y (tangential), z (along the piece), turned by a about z
    mat = np.array([[ca * xr, -sa, ca * ur], [sa * xr, ca, sa * ur], [xz, 0.0, uz]])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.ravel())
    half_l = 1.15 * math.pi * max(rc, r1) / n
    return [0.5 * thick, half_l, 0.5 * (ln + lo + hi)], [rc * ca, rc * sa, zc], quat


class MixingEnv(TaskEnv):
    """Mixing: grasp the loosely held pestle, place it in the mortar, mix in circles (J4).

    The mortar stands free on the table and can be knocked over (``mortar_knocked_over``);
    grains leave it over the rim when stirred fast (module docstring)."""

    task = "mixing"
    HOLD_GEOM = "pestle"
    HOLD_BODY = "pestle"
    HOLD_SLIDE = "pestle_slide"
    TOPPLE_BODY = "mortar"
    TOPPLE_FAILURE = "mortar_knocked_over"
    TICK_FAILURES = (*TaskEnv.TICK_FAILURES, "mortar_knocked_over")
    #: the work starts once the held pestle's lower end is below the rim, inside the wall
    WORK_RULE = (WORK_INSIDE, _RIM, _R_IN)

    @staticmethod
    def _mortar_geoms() -> tuple[str, ...]:
        rings = len(_PROFILE) - 1
        walls = tuple(f"mortar_wall_{i}_{k}" for i in range(rings) for k in range(_RING))
        return ("mortar_foot", "mortar_base", *walls)

    @property
    def FRICTIONLESS_GEOMS(self) -> tuple[str, ...]:  # noqa: N802 - a class-level name elsewhere
        """The pestle, the mortar and the grains; the mortar's table contact is a contact
        pair with its own friction, so the mortar still stands."""
        return ("pestle", *self._mortar_geoms(), *(n for n, *_ in self._grains()))

    def _grains(self) -> list[tuple[str, float, float, float]]:
        """(name, radius, mass in g, friction) of every grain of the condition."""
        out = [(f"salt_{i}", _SALT_R, SALT_GRAIN_G, 0.5) for i in range(SALT_GRAINS)]
        if self.condition == "salt_sugar":
            out += [(f"sugar_{i}", _SUGAR_R, SUGAR_GRAIN_G, 0.9) for i in range(SUGAR_GRAINS)]
        return out

    def _edit(self, spec: mujoco.MjSpec) -> None:
        spec.option.solver = mujoco.mjtSolver.mjSOL_CG
        spec.option.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE  # ~500 DoFs of grains
        spec.option.iterations = 30
        spec.option.ls_iterations = 10
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # module docstring, "Solver"
        # the mortar is one body of 38 boxes and cylinders: testing their bounding boxes
        # directly is cheaper than the midphase's tree, and finds the same contacts
        # (benchmarks/profile_mixing.py: the same demonstrations to the last digit, the bare
        # step 0.88-0.93 of its time)
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE
        stiff = [2.0 * spec.option.timestep, 1.0]  # the stiffest stable contact
        mortar = spec.worldbody.add_body(name="mortar", pos=world(_MORTAR_X, 0.0, 0.0))
        mortar.add_freejoint(name="mortar_free")
        mass, zc, i_side, i_axis = mortar_inertia()
        mortar.explicitinertial = True
        mortar.mass = mass
        mortar.ipos = [0.0, 0.0, zc]
        mortar.inertia = [i_side, i_side, i_axis]
        stone = [0.93, 0.93, 0.9, 1.0]
        mortar.add_geom(
            name="mortar_foot",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[_FOOT_R, _FOOT_H / 2.0, 0.0],
            pos=[0.0, 0.0, _FOOT_H / 2.0],
            rgba=stone,
        )
        bottom = _FLOOR - _FOOT_H
        mortar.add_geom(
            name="mortar_base",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[_R_OUT, bottom / 2.0, 0.0],
            pos=[0.0, 0.0, _FOOT_H + bottom / 2.0],
            rgba=stone,
        )
        for i in range(len(_PROFILE) - 1):
            for k in range(_RING):
                size, pos, quat = _ring_box(i, _R_OUT - _R_IN, _RING, k)
                mortar.add_geom(
                    name=f"mortar_wall_{i}_{k}",
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=size,
                    pos=pos,
                    quat=quat,
                    rgba=stone,
                )
        # spilled grains lie where they land: the table resists rolling (condim 6)
        table = spec.geom("floor")
        table.condim = 6
        table.friction = [table.friction[0], table.friction[1], _TABLE_ROLL]
        # the mortar touches the table through its foot alone, with the foot's friction
        spec.add_exclude(bodyname1="world", bodyname2="mortar")
        spec.add_pair(
            name="mortar_on_table",
            geomname1="mortar_foot",
            geomname2="floor",
            condim=3,
            friction=[_TABLE_MU, _TABLE_MU, 0.005, 0.0001, 0.0001],
            solref=stiff,
        )
        pe = self._hang_on_slide(spec, "pestle", _PESTLE_Z0, _PESTLE_TRAVEL)
        pe.add_geom(
            name="pestle",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0.0, 0.0, _PESTLE_R, 0.0, 0.0, _PESTLE_R + _PESTLE_LEN],
            size=[_PESTLE_R, 0.0, 0.0],
            mass=0.05,
            rgba=[0.85, 0.8, 0.7, 1.0],
            friction=[0.5, 0.005, 0.0001],
            contype=1,
            conaffinity=1,
        )
        pe.add_site(name="pestle_tip", pos=[0.0, 0.0, 2.0 * _PESTLE_R + _PESTLE_LEN], size=[0.003])
        frame_sensor(spec, "work", (SITE, "pestle_tip"), (XBODY, "mortar"))
        for name, radius, grams, mu in self._grains():
            g = spec.worldbody.add_body(name=name, pos=world(_MORTAR_X, 0.0, 0.2))
            g.add_freejoint()
            g.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[radius, 0.0, 0.0],
                mass=grams / 1000.0,
                friction=[mu, 0.005, 0.0001],
                solref=stiff,
                solimp=_GRAIN_SOLIMP,
                solmix=_GRAIN_SOLMIX,
                rgba=[0.95, 0.95, 0.97, 1.0] if name.startswith("salt") else [0.85, 0.65, 0.2, 1],
                contype=1,
                conaffinity=1,
            )

    def _setup(self) -> None:
        m = self.model
        grains = self._grains()
        self._grain_bodies = np.array([self._bid(n) for n, *_ in grains])
        self._grain_radius = np.array([r for _, r, _, _ in grains])
        self._grain_mass_g = np.array([g for _, _, g, _ in grains])
        self._grain_qadr = np.array(
            [int(m.jnt_qposadr[m.body_jntadr[b]]) for b in self._grain_bodies]
        )
        self.initial_g = float(self._grain_mass_g.sum())
        self._pestle = frozenset({self._gid("pestle")})
        self._grain_geoms = frozenset({self._gid(n) for n, *_ in grains})
        self._mortar_body = self._bid("mortar")
        self._mortar_qadr = int(m.jnt_qposadr[m.body_jntadr[self._mortar_body]])
        self._mortar_pos0 = m.body_pos[self._mortar_body].copy()
        self._mortar_place = self._mortar_pos0.copy()
        self._pestle_body = self._bid("pestle")
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "pestle_slide")
        self._slide_q = int(m.jnt_qposadr[j])
        #: the empty mortar's mass (kg); the tilt past which its weight turns it over
        self.mortar_mass = float(m.body_mass[self._mortar_body])
        self.topple_angle = math.atan2(_FOOT_R, float(m.body_ipos[self._mortar_body][2]))

    def _place(self, rng: np.random.Generator, offset: np.ndarray) -> None:
        d = self.data
        noise = np.array([*jitter(rng, 0.002, 2), 0.0])
        centre = self._mortar_pos0 + noise + offset
        self._mortar_place = centre.copy()
        q = self._mortar_qadr
        d.qpos[q : q + 3] = centre
        d.qpos[q + 3 : q + 7] = (1.0, 0.0, 0.0, 0.0)
        # grains on a square grid in the bowl, layer by layer, salt first, jittered
        pitch = 2.0 * _SUGAR_R + 0.0008
        g = np.arange(-0.06, 0.0601, pitch)
        xx, yy = np.meshgrid(g, g)
        cells = np.c_[xx.ravel(), yy.ravel()]
        rc = np.hypot(cells[:, 0], cells[:, 1])
        n = len(self._grain_bodies)
        pos: list[tuple[float, float, float]] = []
        layer = 0
        while len(pos) < n:
            z = _FLOOR + _SUGAR_R + 0.0003 + layer * pitch
            # the bowl's radius at the grain's lowest point, less a grain and a margin
            free = cells[rc < float(inner_radius(z - _SUGAR_R + 1e-4)) - _SUGAR_R - 0.001]
            order = rng.permutation(len(free))
            for i in order[: n - len(pos)]:
                pos.append((*free[i], z))
            layer += 1
        p = np.asarray(pos) + np.c_[jitter(rng, 0.0002, (n, 2)), np.zeros(n)]
        for k, adr in enumerate(self._grain_qadr):
            d.qpos[adr : adr + 3] = centre + p[k]
            d.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
        d.qpos[self._slide_q] = _PESTLE_TRAVEL

    def _engage(self) -> None:
        self._engage_slide()

    def grains_in_mortar_frame(self) -> np.ndarray:
        """Every grain's centre in the mortar's frame at its current pose: (n, 3), m."""
        d = self.data
        b = self._mortar_body
        rel = d.xpos[self._grain_bodies] - d.xpos[b]
        rot = d.xmat[b].reshape(3, 3)
        # rel @ rot, element-wise in a fixed order (a BLAS product's kernel depends on the CPU)
        return rel[:, 0:1] * rot[0] + rel[:, 1:2] * rot[1] + rel[:, 2:3] * rot[2]

    def _spilled_mask(self) -> np.ndarray:
        """A grain is spilled once its centre is outside the mortar (module docstring)."""
        p = self.grains_in_mortar_frame()
        r = np.hypot(p[:, 0], p[:, 1])
        z = p[:, 2]
        inside = np.isfinite(p).all(axis=1) & (r <= _R_OUT)
        inside &= (z >= 0.0) & (z <= _RIM + _SPILL_ABOVE_RIM)
        return ~inside

    def _grain_force(self) -> float:
        m, d = self.model, self.data
        fx = fy = 0.0
        f6 = np.zeros(6)
        f = np.zeros(3)
        pestle = self._gid("pestle")
        for i in self._pairs(self._pestle, self._grain_geoms):
            mujoco.mj_contactForce(m, d, int(i), f6)
            # world force, on geom2 by geom1: frame^T f (MuJoCo's own product, not BLAS)
            mujoco.mju_mulMatTVec3(f, d.contact.frame[i], f6[:3])
            sign = 1.0 if int(d.contact.geom[i, 1]) == pestle else -1.0
            fx += sign * f[0]
            fy += sign * f[1]
        return math.hypot(fx, fy)

    def mortar_tilt(self) -> float:
        """Tilt of the mortar's axis from the vertical now (rad)."""
        return math.acos(max(-1.0, min(1.0, float(self.data.xmat[self._mortar_body, 8]))))

    def mortar_shift(self) -> float:
        """How far the mortar has slid on the table from where it was placed (m)."""
        c = self.data.xpos[self._mortar_body]
        return math.hypot(c[0] - self._mortar_place[0], c[1] - self._mortar_place[1])

    def metrics(self) -> dict[str, float]:
        """``spilled_g`` + ``remaining_g`` = the initial grain mass, exactly (a partition of
        the grains, each of a dyadic mass); ``grain_force_n``: the horizontal resultant of the
        grains' contact forces on the pestle, the resistance to stirring."""
        self.tick()
        spilled = self._spilled_mask()
        return {
            "spilled_g": float(self._grain_mass_g[spilled].sum()),
            "remaining_g": float(self._grain_mass_g[~spilled].sum()),
            "grain_force_n": self._grain_force(),
            "grasped": float(self.grasped),
        }

    def operator_trajectory(
        self, frequency: float, seed: int = 0, *, amplitude: float = 1.0
    ) -> TaskTrajectory:
        """Approach over the mortar, grasp the pestle, place it among the grains, mix.

        The circle (radius 32 mm ±10 % about where the mortar was placed) runs the pestle
        round against the sides of the bowl and makes the hand's distance from the base,
        hence J4, peak once per turn.  Variability as in wiping.
        """
        f = check_frequency(frequency)
        rng = np.random.default_rng([check_seed(seed), 2])
        dur = 1.0 + jitter(rng, 0.1, 3)
        c = self._mortar_place
        xc, yc = float(c[0]), float(c[1] - BASE_Y)
        radius = _MIX_RADIUS * (1.0 + float(jitter(rng, 0.1)))
        # TCP -> tip; the pestle hangs at its slide's lower stop when the fingers close on it
        reach = _PESTLE_Z0 + _PESTLE_TRAVEL + _PESTLE_LEN + 2 * _PESTLE_R - 0.09
        tip_z = _FLOOR + 0.006 + float(jitter(rng, 0.001))
        above: Pose = (xc, yc, _RIM + reach + 0.03, math.pi, 0.0, _GRIP_OPEN)
        held: Pose = (xc, yc, _RIM + reach + 0.03, math.pi, 0.0, _GRIP_SQUEEZE)
        placed: Pose = (xc, yc, tip_z + reach, math.pi, 0.0, _GRIP_SQUEEZE)
        keys = [
            ("approach", 1.2 * dur[0], above),
            ("grasp", 1.2 * dur[1], held),
            ("press", 1.4 * dur[2], placed),
        ]
        wander = wobble(rng)
        return TaskTrajectory(
            f,
            _HOME_POSE,
            keys,
            "mix",
            lambda phi: (radius * np.sin(phi), radius * np.cos(phi), 0.0, 0.0, 0.0, 0.0),
            amplitude=amplitude,
            wobble=wander,
        )

    def camera(self) -> mujoco.MjvCamera:
        cam = super().camera()
        cam.lookat[:] = world(_MORTAR_X - 0.04, 0.0, 0.12)
        cam.distance, cam.elevation = 0.75, -28.0
        return cam
