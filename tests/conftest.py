"""Test session setup: the CPU pins before any library loads, and a headless OpenGL
backend for the offscreen renders of vfilc.media.render.

MuJoCo picks its GL backend from MUJOCO_GL when it is first imported, so it is set here,
before any test module imports mujoco.  EGL (Mesa's llvmpipe without a GPU, Debian
packages libegl1 and libgl1-mesa-dri) renders as fast as OSMesa here and uses a GPU where
there is one; ``MUJOCO_GL=osmesa pytest`` (package libosmesa6) also works.
"""

import os

import vfilc  # noqa: F401 - first: pins the CPU-dependent library choices (vfilc.core.determinism)

os.environ.setdefault("MUJOCO_GL", "egl")
