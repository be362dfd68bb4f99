"""The box a camera held level would see: the chaser's roll and pitch taken out of the observation.

The paper's camera is fixed to the body. A multirotor tilts to move: at cruise the nose, and the
camera with it, points 5-20 deg down (median 6.5 deg in the vision chase's logs), so a box the
policy centres puts the chaser above the intruder (the line of sight ran a median 5 deg downwards),
and when the chaser then brakes and pitches up, the image swings up by as much and an intruder below
leaves by the bottom edge: 16 of the 28 vision losses of episodes 151-500 left by the top or the
bottom (11 by the bottom).

``level_box`` moves the box's centre to where the same line of sight would fall in the image of a
camera on a gimbal that holds roll and pitch at zero (the mount tilt kept, the heading followed), as
a gimballed camera or an FPV pilot's horizon would have it; or held ``hold_down_deg`` nose down
(``--level-box 6``: the body-fixed camera's attitude at cruise, so a centred box keeps the chaser
the few degrees above the intruder that the paper's camera kept it, without the swing when it
brakes). Size is kept (it stands for the range). Centring the level box holds the intruder on the
chaser's own horizon whatever its tilt. Only the observation changes: the reward, the loss of sight
and everything logged stay those of the real, body-fixed image. Measured with the shipped policy
(trained on the camera's boxes): fewer exits at the bottom, more close passes; off by default
(docs/results-log.md, "Also tried").

The attitude is the chaser's latest ATTITUDE; camera geometry as in ``agent.kinematics`` (pinhole
at the image centre, square pixels).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agent.vision.ego_motion import matrix_from_euler

Box = tuple[float, float, float, float]

BOX_FRAMES = ("camera", "level")


def level_point(u: float, v: float, roll: float, pitch: float, *, hfov_rad: float = math.radians(90.0),
                aspect: float = 4.0 / 3.0, mount_pitch_rad: float = 0.0,
                hold_pitch_rad: float = 0.0) -> tuple[float, float]:
    """A normalised image point (0..1, y down) of the body-fixed camera -> the same ray in the image
    of the camera held at roll 0 and pitch ``hold_pitch_rad`` (0: level; negative: nose down),
    clamped to [0, 1] (a ray that camera would not see keeps its side)."""
    tan_h = math.tan(hfov_rad / 2.0)
    tan_v = tan_h / aspect
    # the ray in camera axes (optical axis, right, down), then in the body's FRD (mount tilt up)
    ray_cam = np.array([1.0, (2.0 * u - 1.0) * tan_h, (2.0 * v - 1.0) * tan_v])
    mount = matrix_from_euler(0.0, mount_pitch_rad, 0.0)  # body from camera: a tilt up, as a nose up
    ray_body = mount @ ray_cam
    # level heading frame from body: the ZYX attitude without its yaw
    ray_level = matrix_from_euler(roll, pitch, 0.0) @ ray_body
    # in the axes of a camera with the same tilt on a body held at the hold pitch
    ray = mount.T @ matrix_from_euler(0.0, hold_pitch_rad, 0.0).T @ ray_level
    forward, right, down = (float(x) for x in ray)
    if forward <= 1e-6:  # behind the level camera: push it to the edge it lies towards
        big = 1e6
        lu, lv = 0.5 + math.copysign(big, right), 0.5 + math.copysign(big, down)
    else:
        lu = 0.5 + 0.5 * right / (forward * tan_h)
        lv = 0.5 + 0.5 * down / (forward * tan_v)
    return min(max(lu, 0.0), 1.0), min(max(lv, 0.0), 1.0)


def level_box(box: Box | None, attitude: Sequence[float] | None, *, hfov_deg: float = 90.0,
              aspect: float = 4.0 / 3.0, mount_pitch_deg: float = 0.0, hold_down_deg: float = 0.0) -> Box | None:
    """``box`` (normalised x0, y0, x1, y1) moved to the image of the camera held level, or
    ``hold_down_deg`` nose down; the same size. None stays None, and with no (or a non-finite)
    attitude the box is returned as it is."""
    if box is None or attitude is None:
        return box
    roll, pitch = float(attitude[0]), float(attitude[1])
    if not (math.isfinite(roll) and math.isfinite(pitch)):
        return box
    x0, y0, x1, y1 = box
    cu, cv = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    lu, lv = level_point(cu, cv, roll, pitch, hfov_rad=math.radians(hfov_deg), aspect=aspect,
                         mount_pitch_rad=math.radians(mount_pitch_deg), hold_pitch_rad=-math.radians(hold_down_deg))
    du, dv = lu - cu, lv - cv
    return (x0 + du, y0 + dv, x1 + du, y1 + dv)
