"""``chase``: one command line for the whole stack.

Each sub-command lives in its own module exposing ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported only when their command runs, so ``chase sitl`` never loads torch.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import signal
import sys

# command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "sitl": ("autopilot_bridge.sitl", "run the SITL emulator (JSBSim world + ArduCopter-like MAVLink autopilots)"),
    "snapshot": ("flightsim.snapshot", "render the chaser's view with the true box drawn"),
    "dataset": ("flightsim.dataset", "render a YOLO-format labelled dataset"),
    "detector": ("agent.vision.cli", "train or evaluate the intruder detector"),
    "train": ("agent.train", "train the DDPG chaser against the SITL"),
    "eval": ("agent.evaluate", "evaluate a chaser policy"),
    "fly": ("chase.fly", "fly a chaser policy against any MAVLink vehicle in real time"),
    "plots": ("agent.plots", "draw the paper's figures from a run folder"),
    "replay": ("chase.replay", "replay scripted intruder missions against a policy"),
    "tally": ("chase.tally", "merge chunked evaluations into one summary; compare two, paired by episode"),
    "losses": ("chase.losses", "where a vision evaluation lost the intruder: occlusion, clutter, misses, close passes"),
}


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    chosen = next((a for a in argv if not a.startswith("-")), None)
    wants_help = "-h" in argv or "--help" in argv
    parser = argparse.ArgumentParser(prog="chase", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        sp.set_defaults(_module=module)
        if name == chosen or (wants_help and chosen is None):
            # Only the chosen command's options are built (import cost), and all of them for --help.
            try:
                importlib.import_module(module).add_arguments(sp)
            except ModuleNotFoundError as exc:
                if exc.name != module:
                    raise
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * args.verbose if args.verbose else logging.INFO
    logging.basicConfig(level=max(level, logging.DEBUG), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    # SIGTERM (kill, a job scheduler, systemd) unwinds like Ctrl-C, so every command's context
    # managers run: the SITL a `chase train` / `chase eval` started is stopped, logs are closed.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    module = importlib.import_module(args._module)
    from agent.sitl_process import InstanceInUse, SitlExited
    from agent.vehicle import VehicleError

    log = logging.getLogger("chase")
    try:
        return int(module.run(args) or 0)
    except InstanceInUse as exc:  # a usage error, not a crash: say it without a traceback
        log.error("chase %s: %s", args.command, exc)
        return 2
    except (VehicleError, SitlExited, FileNotFoundError) as exc:
        # The vehicle went silent or refused, the simulator died, a file is missing: the message
        # says which; the traceback (with -vv) is for whoever debugs the code, not the run.
        log.error("chase %s: %s", args.command, exc)
        log.debug("where it was raised", exc_info=True)
        return 1


if __name__ == "__main__":
    sys.exit(main())
