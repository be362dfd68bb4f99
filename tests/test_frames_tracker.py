"""CAMERA_TRACKING_IMAGE_STATUS -> normalised box, from real pymavlink-encoded messages."""

from __future__ import annotations

import math

import pytest

from agent.mavconn import ensure_mavlink2
from agent.tracker import TrackerReader, box_from_status

nan = float("nan")


def _status(status, mode, *vals, src=(1, 100)):
    m = ensure_mavlink2()
    mav = m.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    msg = m.MAVLink_camera_tracking_image_status_message(status, mode, 4, *vals, 0)
    rx = m.MAVLink(None)
    return rx.parse_char(bytearray(msg.pack(mav)))  # through the wire format, NaNs and all


def test_rectangle_box_is_normalised_and_clipped() -> None:
    tb = box_from_status(_status(1, 2, 0.5, 0.5, nan, 0.4, 0.45, 0.6, 0.55))
    assert tb.box == pytest.approx((0.4, 0.45, 0.6, 0.55)) and not tb.coasting
    tb = box_from_status(_status(1, 2, nan, nan, nan, -0.2, 0.9, 0.1, 1.3))
    assert tb.box == pytest.approx((0.0, 0.9, 0.1, 1.0))  # clipped to the image


@pytest.mark.parametrize(
    "args",
    [
        (0, 0, *([nan] * 7)),  # idle
        (2, 2, nan, nan, nan, 0.1, 0.1, 0.2, 0.2),  # error flag
        (1, 2, nan, nan, nan, nan, 0.1, 0.2, 0.2),  # NaN corner
        (1, 2, nan, nan, nan, 1.2, 0.1, 1.5, 0.2),  # entirely outside
        (1, 0, 0.5, 0.5, 0.1, nan, nan, nan, nan),  # no tracking mode
    ],
)
def test_unknown_or_invalid_means_no_box(args) -> None:
    assert box_from_status(_status(*args)).box is None


def test_point_mode_and_coasting() -> None:
    tb = box_from_status(_status(8, 1, 0.5, 0.5, 0.1, nan, nan, nan, nan), aspect=4 / 3)
    assert tb.coasting and tb.box == pytest.approx((0.4, 0.5 - 0.1 * 4 / 3, 0.6, 0.5 + 0.1 * 4 / 3))


def test_reader_only_listens_to_its_camera() -> None:
    r = TrackerReader(camera_sysid=1, camera_compid=100)
    assert r.handle(_status(1, 2, nan, nan, nan, 0.1, 0.1, 0.2, 0.2, src=(2, 100))) is None
    assert r.handle(_status(1, 2, nan, nan, nan, 0.1, 0.1, 0.2, 0.2, src=(1, 1))) is None
    assert r.handle(_status(1, 2, nan, nan, nan, 0.1, 0.1, 0.2, 0.2)).box is not None and r.count == 1
    assert math.isclose(r.latest.box[2], 0.2, rel_tol=1e-6)
