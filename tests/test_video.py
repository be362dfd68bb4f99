"""Frames from the companion computer's own camera (agent.video.VideoFeed, `chase fly --video`),
read through a real cv2.VideoCapture from real video files and a live HTTP stream, into the vision
path (`chase fly --video` itself: tests/test_fly.py and tests/test_fly_sitl.py)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from video_helpers import MjpegServer, read_stamp, red_frames, rendered_chase_video, write_video

from agent.video import VideoFeed, video_source_arg


def _wait_ended(feed: VideoFeed, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not feed.ended and time.monotonic() < deadline:
        time.sleep(0.01)
    assert feed.ended, "the file never ended"


def test_a_file_plays_at_its_frame_rate_in_rgb_and_every_frame_arrives(tmp_path) -> None:
    path = write_video(tmp_path / "red.avi", red_frames(10), fps=20.0)
    feed = VideoFeed(str(path))
    assert feed.is_file and feed.realtime and feed.fps == pytest.approx(20.0)
    t0 = time.monotonic()
    feed.start()
    got = []
    while not feed.ended and time.monotonic() - t0 < 10:
        got += feed.pop_frames()
        time.sleep(0.02)
    elapsed = time.monotonic() - t0
    got += feed.pop_frames()
    feed.stop()
    assert [f.index for f in got] == list(range(1, 11))
    assert elapsed >= 0.3  # 10 frames at 20 fps are 0.45 s of video, not a burst
    r, g, b = (int(v) for v in got[0].image[5, 100])
    assert r > 200 and g < 50 and b < 50, "frames must come out RGB, as the detector wants"
    assert got[0].image.shape == (120, 160, 3) and got[0].image.dtype == np.uint8
    assert got[0].capture_time_s is None and got[0].attitude_q is None  # unknown: ATTITUDE is used
    assert feed.stats.completed == 10 and feed.stats.lost == 0


def test_only_the_newest_frames_wait_for_a_slow_reader(tmp_path) -> None:
    path = write_video(tmp_path / "red.avi", red_frames(12), fps=20.0)
    feed = VideoFeed(str(path), realtime=False, queue_len=4)
    feed.start()
    _wait_ended(feed)
    frames = feed.pop_frames()
    feed.stop()
    assert [f.index for f in frames] == [9, 10, 11, 12] and feed.latest.index == 12
    assert feed.pop_frames() == []


def test_a_looping_file_starts_again_at_its_end(tmp_path) -> None:
    path = write_video(tmp_path / "red.avi", red_frames(5), fps=20.0)
    feed = VideoFeed(str(path), realtime=False, loop=True, queue_len=100)
    feed.start()
    deadline = time.monotonic() + 10
    while feed.stats.completed < 12 and time.monotonic() < deadline:
        time.sleep(0.01)
    feed.stop()
    frames = feed.pop_frames()
    assert not feed.ended and feed.plays >= 3 and len(frames) >= 12
    first, sixth = frames[0].image, frames[5].image  # the same picture, one play apart
    assert np.abs(first.astype(int) - sixth.astype(int)).mean() < 2.0
    assert [f.index for f in frames[:12]] == list(range(1, 13))  # indices keep counting


def test_a_live_http_stream_is_read_as_it_comes_and_reopened_when_it_stops() -> None:
    with MjpegServer(frames=20, fps=20.0) as server:  # each connection streams 20 frames, then closes
        feed = VideoFeed(server.url, queue_len=4)
        assert not feed.is_file and not feed.realtime  # a live source: no pacing of our own
        feed.start()
        deadline = time.monotonic() + 15
        while (feed.reopened < 1 or feed.stats.completed < 30) and time.monotonic() < deadline:
            time.sleep(0.05)
        frames = feed.pop_frames()
        feed.stop()
    # the stream closed after 20 frames; the feed retried, opened it again and read on
    assert feed.reopened >= 1 and feed.stats.completed >= 30 and feed.stats.dropped >= 1
    indices = [f.index for f in frames]  # only the newest four waited
    assert len(indices) == 4 and indices == list(range(indices[0], indices[0] + 4)) and indices[-1] >= 30
    r, g, b = (int(v) for v in frames[-1].image[100, 150])
    assert read_stamp(frames[-1].image) == (indices[-1] - 1) % 20  # each connection counts from 0
    assert r > 200 and g < 50 and b < 50
    assert not feed.ended  # a live source that stops is not over


def test_sources_parse_and_a_missing_one_is_a_clear_error(tmp_path) -> None:
    assert video_source_arg("0") == 0 and video_source_arg(" 2 ") == 2
    assert video_source_arg("rtsp://127.0.0.1:8554/cam") == "rtsp://127.0.0.1:8554/cam"
    with pytest.raises(ValueError):
        video_source_arg("  ")
    with pytest.raises(OSError, match="cannot open video source .*nope.avi"):
        VideoFeed(str(tmp_path / "nope.avi"))


@pytest.mark.slow
def test_the_shipped_detector_tracks_an_intruder_in_a_rendered_video(tmp_path) -> None:
    """Rendered frames -> an MJPG file -> VideoFeed -> VisionSource (the shipped detector and filter)."""
    from agent.boxsource import VisionSource
    from agent.vision.cnn_detector import CnnDetector

    path, truths = rendered_chase_video(tmp_path / "chase.avi")
    feed = VideoFeed(str(path))
    source = VisionSource(CnnDetector(), receiver=feed, ego_motion=None)
    feed.start()
    near = boxes = 0
    for _ in range(int(10 * 12)):  # one control step per frame period, until the file has played
        ended = feed.ended
        time.sleep(1 / 12.0)
        box = source.box()
        if box is not None and source.last_frame is not None:
            boxes += 1
            tx, ty = truths[source.last_frame.index - 1]
            near += math.hypot((box[0] + box[2]) / 2 - tx, (box[1] + box[3]) / 2 - ty) < 0.03
        if ended:
            break
    feed.stop()
    assert boxes >= 10 and near >= 0.8 * boxes, (near, boxes)
