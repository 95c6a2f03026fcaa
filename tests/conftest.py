"""Test session setup: the CPU pins before any library loads, and a headless OpenGL
backend for the offscreen renders of vfilc.media.render.

MuJoCo picks its GL backend from MUJOCO_GL when it is first imported, so it is set here,
before any test module imports mujoco.  EGL (Mesa's llvmpipe without a GPU, Debian
packages libegl1 and libgl1-mesa-dri) renders as fast as OSMesa here and uses a GPU where
there is one; ``MUJOCO_GL=osmesa pytest`` (package libosmesa6) also works.
"""

import os
from pathlib import Path

import pytest

import vfilc  # noqa: F401 - before numpy, torch or numba load: pins their CPU choices

os.environ.setdefault("MUJOCO_GL", "egl")


_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def paper_tex() -> Path:
    """The paper's LaTeX source, in ``shared/paper/`` beside the checkout or one folder up
    (a worktree); the test is skipped where it is not there."""
    for up in (_ROOT.parent, _ROOT.parent.parent):
        path = up / "shared" / "paper" / "vfilc-paper.tex"
        if path.exists():
            return path
    pytest.skip("the paper's LaTeX is not beside the project")
