"""Shared test set-up: off-screen EGL rendering and loopback-only ports."""

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
