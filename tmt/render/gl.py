"""Offscreen OpenGL set-up: import this before pyrender anywhere in the project.

pyrender picks its platform from PYOPENGL_PLATFORM at import time (EGL = Mesa llvmpipe
here, no display needed), and 0.1.45 still uses ``np.infty``, which numpy 2 removed.
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
if not hasattr(np, "infty"):
    np.infty = np.inf  # type: ignore[attr-defined]

import pyrender

__all__ = ["pyrender"]
