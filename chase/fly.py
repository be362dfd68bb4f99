"""``chase fly``: ``agent.fly`` (the real-time chase of any MAVLink vehicle), plus ``--out DIR``, the
flight's run folder (``chase.fly_record``): the agent stays free of the run-folder code."""

from __future__ import annotations

import argparse
from pathlib import Path

from agent import fly


def add_arguments(parser: argparse.ArgumentParser) -> None:
    fly.add_arguments(parser)
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="write the flight's run folder here: agent.tlog, steps.csv, metrics.json, plots and "
                             "camera.mp4 (the detector's frames with the box); default: none")
    parser.add_argument("--no-video", action="store_true", help="--out without camera.mp4")


def run(args: argparse.Namespace) -> int:
    if args.out is None:
        return fly.run(args)
    from chase.fly_record import FlightRecord

    return fly.run(args, recorder=FlightRecord(args.out, args, video=not args.no_video))
