"""The ``fusionmot`` console script.

Sub-commands are thin: each lives in its own module exposing
``add_arguments(parser)`` and ``run(args) -> int``, imported only when used so that
``fusionmot --help`` stays fast and the core installs without the heavy extras. Every
command's ``--help`` shows the defaults (:class:`HelpFormatter`), so the modules only write
what an option means.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import shlex
import sys
from collections.abc import Sequence

from . import __version__

__all__ = ["main", "HelpFormatter", "command_parser"]

#: sub-command -> (module, help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("fusionmot.apps.demo", "run the full pipeline on a simulated scenario and report"),
    "kitti": ("fusionmot.apps.kitti", "track KITTI published detections and evaluate HOTA"),
    "train-detector": ("fusionmot.apps.train_detector", "train the monocular 3D detector"),
    "eval-detector": ("fusionmot.apps.eval_detector", "evaluate the monocular 3D detector"),
    "train-refiner": ("fusionmot.apps.train_refiner", "train the detector's depth refiner"),
    "sim-bag": ("fusionmot.apps.sim_bag", "write a simulated drive as a ROS 1 / ROS 2 bag or MCAP"),
    "track": ("fusionmot.apps.track", "track the objects of a recording (ROS bag, MCAP)"),
    "tune": ("fusionmot.apps.tune", "evaluate a grid of kitti settings on the train split, on Ray"),
}


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Append ``(default: X)`` to an option's help unless there is nothing to show.

    Nothing is added when the help already states its default (the word "default"), when the
    default is ``None`` (the option is off or the value comes from elsewhere, which the help
    says) or ``False`` (a flag).
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default" in text.lower() or action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def command_parser(command: str) -> argparse.ArgumentParser:
    """The argument parser of ``fusionmot COMMAND`` (imports the command's module)."""
    module = importlib.import_module(COMMANDS[command][0])
    parser = argparse.ArgumentParser(
        prog=f"fusionmot {command}", description=COMMANDS[command][1],
        formatter_class=HelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more logging (-vv: debug, and tracebacks on errors)")
    module.add_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fusionmot`` command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="fusionmot", description="Camera-LiDAR fusion multi-object tracking (Pieroni et al.).",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more logging (-vv: debug, and tracebacks on errors)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    # Global options come before the command name; everything after it belongs to the command.
    split = next((i for i, arg in enumerate(argv) if not arg.startswith("-")), len(argv))
    head = parser.parse_args(argv[: split + 1])
    if head.command is None:
        parser.print_help()
        return 2
    cmd_parser = command_parser(head.command)
    module = importlib.import_module(COMMANDS[head.command][0])  # loaded by command_parser
    args = cmd_parser.parse_args(argv[split + 1 :])
    args.verbose += head.verbose
    args.command_line = "fusionmot " + " ".join(shlex.quote(a) for a in argv)  # for the record
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(module.run(args) or 0)
    except (ValueError, OSError) as exc:
        # bad input (options, config values, files, an output folder that cannot be made):
        # the message names the field or path and the value; a traceback only helps a
        # developer, so only with -vv
        if args.verbose >= 2:
            raise
        print(f"fusionmot {head.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
