"""The task's per-tick checks, compiled with numba: the grasp lock's load and one tick of a
task's bookkeeping (grasp, work rule, release, topple, faults).

The kernel reads a task's integer configuration and float thresholds by the slot names
defined here (``C_*``, ``T_*``), its bookkeeping state by ``TS_*``, and returns one of the
``K_*`` outcomes; :class:`vfilc.sim.tasks.base.TaskEnv` fills the slots.
"""

from __future__ import annotations

import math

import numba

__all__ = [
    "TS_GRASPED",
    "TS_EVER",
    "TS_LOST",
    "TS_RELEASE_T",
    "TS_WORK_T",
    "TS_WORK_VALUE",
    "TS_TOPPLE_T",
    "TS_WORKING",
    "K_OK",
    "K_ENGAGE",
    "K_RELEASE",
    "K_NONFINITE",
    "K_WARNING",
    "K_FLUNG",
    "K_MISSED",
    "K_TOPPLED",
    "LOCK_SLIDE",
    "LOCK_WELD",
    "C_PAD_A",
    "C_PAD_B",
    "C_FINGER_A",
    "C_FINGER_B",
    "C_RULE",
    "C_WORK",
    "C_GRIP",
    "C_KIND",
    "C_DOF",
    "C_QADR",
    "C_BODY",
    "C_CONTACT",
    "C_LIMIT",
    "C_HAND",
    "C_UPRIGHT",
    "C_GRIP_QPOS",
    "C_WARN",
    "T_GRASP",
    "T_RELEASE",
    "T_GRIP_CLOSED",
    "T_WORK_A",
    "T_WORK_B",
    "T_RADIUS",
    "T_ENC",
    "T_SLIP",
    "T_MID",
    "T_TOPPLE",
    "WORK_FORCE",
    "WORK_INSIDE",
    "WORK_ABOVE",
    "lock_load",
    "task_tick",
]


# Rows of a task's bookkeeping state (TaskEnv._ts); TS_WORKING: the work rule held this period
(TS_GRASPED, TS_EVER, TS_LOST, TS_RELEASE_T, TS_WORK_T, TS_WORK_VALUE, TS_TOPPLE_T,
 TS_WORKING) = range(8)  # fmt: skip


# What the kernel returns.
K_OK, K_ENGAGE, K_RELEASE, K_NONFINITE, K_WARNING, K_FLUNG, K_MISSED, K_TOPPLED = range(8)


# The grasp lock: the held object on a slide along the hand (wiping, mixing) or welded to it
# (shaking).
LOCK_SLIDE, LOCK_WELD = 0, 1


# Entries of a task's integer configuration (TaskEnv._cfg); the fatal warnings' indices follow.
(C_PAD_A, C_PAD_B, C_FINGER_A, C_FINGER_B, C_RULE, C_WORK, C_GRIP, C_KIND, C_DOF,
 C_QADR, C_BODY, C_CONTACT, C_LIMIT, C_HAND, C_UPRIGHT, C_GRIP_QPOS,
 C_WARN) = range(17)  # fmt: skip


# Entries of the float thresholds (TaskEnv._thr): the pads' grasp force (N), how long the pads
# may be off the object before the grasp is released (s), the sensed gripper angle below which
# the fingers closed on nothing (rad), the work rule's two thresholds, the scene's radius (m),
# the encoder's resolution (rad), the load the grasp holds before it slips (N), the middle of a
# slide lock's travel, and the cosine of the tilt beyond which a standing object has been
# knocked over.
(T_GRASP, T_RELEASE, T_GRIP_CLOSED, T_WORK_A, T_WORK_B, T_RADIUS, T_ENC, T_SLIP, T_MID,
 T_TOPPLE) = range(10)  # fmt: skip


# What a task's work rule compares (TaskEnv.WORK_RULE): the work has started once the object
# is held and ...
#: ... the normal force of a contact sensor exceeds a threshold (wiping);
WORK_FORCE = 0


#: ... a point (framepos in an object's frame) is inside a cylinder below a height (mixing);
WORK_INSIDE = 1


#: ... a body (framepos in another body's frame) has risen above a height (shaking).
WORK_ABOVE = 2


@numba.njit(cache=True)
def lock_load(sd, cfg, thr, xmat, qpos, qfrc_c):  # pragma: no cover - compiled
    """Load the grasp carries (N): the force the hand exerts on the held object, lock and
    finger pads together (the pads' squeeze is internal to the grasp and cancels; what is left
    holds the object's weight and inertia and the pull of whatever else touches it).

    The lock's part comes from quantities MuJoCo keeps for every step: the constraint force on
    the object's joint (``qfrc_constraint``) minus what contacts (a contact sensor on the
    object's subtree) and, for a slide, its travel limit (``jointlimitfrc``) contribute; the
    pads' part from their contact sensors.  A slide's load is along the slide (to within its
    dry friction, 0.2 N, which no sensor reports); a weld's is the translational part.
    """
    adr = cfg[C_CONTACT]
    f0, f1, f2 = 0.0, 0.0, 0.0
    if sd[adr] > 0.0:  # the subtree's net contact force on the rest of the world
        f0, f1, f2 = sd[adr + 1], sd[adr + 2], sd[adr + 3]
    # what the hand (its fingers and pads) exerts on the object by contact: with the lock,
    # all the hand exerts on it (the sensor gives the object's force on the hand)
    p0, p1, p2 = 0.0, 0.0, 0.0
    a = cfg[C_HAND]
    if sd[a] > 0.0:
        p0, p1, p2 = -sd[a + 1], -sd[a + 2], -sd[a + 3]
    dof = cfg[C_DOF]
    if cfg[C_KIND] == LOCK_SLIDE:
        b = cfg[C_BODY]
        ax0, ax1, ax2 = xmat[b, 2], xmat[b, 5], xmat[b, 8]
        # the limit's force pushes away from the stop the slide rests against
        limit = sd[cfg[C_LIMIT]]
        if qpos[cfg[C_QADR]] > thr[T_MID]:
            limit = -limit
        lock = qfrc_c[dof] - limit + (f0 * ax0 + f1 * ax1 + f2 * ax2)
        return abs(lock + p0 * ax0 + p1 * ax1 + p2 * ax2)
    g0 = qfrc_c[dof] + f0 + p0
    g1 = qfrc_c[dof + 1] + f1 + p1
    g2 = qfrc_c[dof + 2] + f2 + p2
    return math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)


@numba.njit(cache=True)
def task_tick(ts, sd, cfg, thr, xmat, qpos, qvel, qfrc_c, xpos, warn, t):
    """One control period of a task's bookkeeping, after ``mj_step``; returns a code.

    ``cfg`` (ints): sensordata addresses of pad A's and pad B's contact sensors with the held
    object, their finger bodies, the work rule and its sensor, the sensed gripper angle, the
    lock's kind, joint and sensors, the standing object's ``upright`` sensor (-1: none),
    whether the gripper angle is read from ``qpos`` (no bus delay) instead of ``sd``, the
    fatal warnings.  ``thr`` (floats): grasp force, release time, missed-grip angle, the work
    rule's two thresholds, scene radius, encoder resolution, slip load, the slide's middle,
    the cosine of the knock-over tilt.  Faults first (the state cannot be trusted), then the
    grasp rule with its slip limit, then the work rule; a standing object knocked over (its
    axis tilted past the limit; the time is kept), then fingers closed on nothing.
    """  # pragma: no cover - compiled
    for i in range(qpos.shape[0]):
        if not math.isfinite(qpos[i]):
            return K_NONFINITE
    for i in range(qvel.shape[0]):
        if not math.isfinite(qvel[i]):
            return K_NONFINITE
    for i in range(C_WARN, cfg.shape[0]):
        if warn[cfg[i]] > 0:
            return K_WARNING
    for b in range(1, xpos.shape[0]):
        for j in range(3):
            if abs(xpos[b, j]) > thr[T_RADIUS]:
                return K_FLUNG
    # normal force of each pad on the object: the contact's net force along the finger's x
    fa = 0.0
    fb = 0.0
    for k in range(2):
        adr = cfg[C_PAD_A + k]
        if sd[adr] > 0.0:
            b = cfg[C_FINGER_A + k]
            f = sd[adr + 1] * xmat[b, 0] + sd[adr + 2] * xmat[b, 3] + sd[adr + 3] * xmat[b, 6]
            if k == 0:
                fa = abs(f) + 1e-12
            else:
                fb = abs(f) + 1e-12
    code = K_OK
    if ts[TS_GRASPED] == 0.0:
        if fa >= thr[T_GRASP] and fb >= thr[T_GRASP]:
            ts[TS_GRASPED] = 1.0
            ts[TS_EVER] = 1.0
            ts[TS_RELEASE_T] = -1.0
            code = K_ENGAGE
    else:
        if fa > 0.0 and fb > 0.0:
            ts[TS_RELEASE_T] = -1.0
        elif ts[TS_RELEASE_T] < 0.0:
            ts[TS_RELEASE_T] = t
        opened = ts[TS_RELEASE_T] >= 0.0 and t - ts[TS_RELEASE_T] > thr[T_RELEASE]
        if opened or lock_load(sd, cfg, thr, xmat, qpos, qfrc_c) > thr[T_SLIP]:
            ts[TS_GRASPED] = 0.0
            ts[TS_LOST] = 1.0
            code = K_RELEASE
    rule = cfg[C_RULE]
    adr = cfg[C_WORK]
    if rule == WORK_FORCE:
        ts[TS_WORK_VALUE] = abs(sd[adr + 3]) if sd[adr] > 0.0 else 0.0
        working = ts[TS_WORK_VALUE] > thr[T_WORK_A]
    elif rule == WORK_INSIDE:
        x, y, z = sd[adr], sd[adr + 1], sd[adr + 2]
        working = z < thr[T_WORK_A] and math.sqrt(x * x + y * y) < thr[T_WORK_B]
    else:
        working = sd[adr + 2] > thr[T_WORK_A]
    ts[TS_WORKING] = 1.0 if working else 0.0
    if ts[TS_WORK_T] < 0.0 and ts[TS_GRASPED] > 0.0 and working:
        ts[TS_WORK_T] = t
    up = cfg[C_UPRIGHT]
    if up >= 0 and sd[up + 2] < thr[T_TOPPLE]:  # z of the object's axis = cos(tilt)
        if ts[TS_TOPPLE_T] < 0.0:
            ts[TS_TOPPLE_T] = t
        if code == K_OK:
            code = K_TOPPLED
    raw = qpos[cfg[C_GRIP]] if cfg[C_GRIP_QPOS] else sd[cfg[C_GRIP]]
    grip = round(raw / thr[T_ENC]) * thr[T_ENC]
    if code == K_OK and ts[TS_GRASPED] == 0.0 and ts[TS_LOST] == 0.0 and grip < thr[T_GRIP_CLOSED]:
        code = K_MISSED
    return code
