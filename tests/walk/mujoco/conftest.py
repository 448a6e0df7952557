"""MuJoCo reads MUJOCO_GL once, on its first import: offscreen EGL for the video's tests unless one is chosen."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
