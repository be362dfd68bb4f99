"""The chaser's camera view: scene from a seed, camera model, ground truth, off-screen renderer.

``flightsim.render.truth`` and ``flightsim.render.camera`` need no OpenGL; importing
``ChaseRenderer`` (lazily, from here) loads pyrender on EGL.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flightsim.render.camera import CameraConfig, CameraPose, camera_pose
from flightsim.render.scene import Scene, SceneConfig, build_scene
from flightsim.render.truth import TruthBox

if TYPE_CHECKING:
    from flightsim.render.renderer import ChaseRenderer, RenderedFrame

__all__ = ["CameraConfig", "CameraPose", "ChaseRenderer", "RenderedFrame", "Scene", "SceneConfig", "TruthBox",
           "build_scene", "camera_pose"]


def __getattr__(name: str):  # noqa: ANN202 - lazy import keeps GL out of truth-only users
    if name in ("ChaseRenderer", "RenderedFrame"):
        from flightsim.render import renderer

        return getattr(renderer, name)
    raise AttributeError(name)
