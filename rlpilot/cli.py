"""The one ``rlpilot`` entry point.

Each verb lives in its own module, which exposes ``configure_parser(parser)`` and
``main(args) -> int``; modules are imported only for the verb being run, so
``rlpilot --help`` and light verbs start fast.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from rlpilot.errors import CliError

VERBS: dict[str, tuple[str, str]] = {
    "sitl": ("rlpilot.sitl.cli", "run the software-in-the-loop simulator process (MAVLink over UDP)"),
    "autopilot": ("rlpilot.autopilot.service", "run the autopilot process: policy (or PID/LQR) behind limits and failsafes"),
    "set-pitch": ("rlpilot.link.gcs", "ground-station helper: set the autopilot's pitch target and wait for confirmation"),
    "set-attitude": ("rlpilot.link.set_attitude", "ground-station helper: set the 6-DOF autopilot's roll and pitch target and wait for confirmation"),
    "set-speed": ("rlpilot.link.set_speed", "ground-station helper: set the longitudinal autopilot's airspeed target and wait for the answer"),
    "demo": ("rlpilot.demo", "simulator + autopilot with the shipped policy, a series of pitch steps, a figures table"),
    "train": ("rlpilot.rl.train", "train a policy with stable-baselines3 and export the policy file"),
    "eval": ("rlpilot.evaluate.cli", "step-response evaluation of controllers (pid, lqr, or a policy file)"),
    "tune": ("rlpilot.rl.tune", "search reward weights and hyper-parameters with Optuna (SQLite or a shared PostgreSQL study)"),
    "export": ("rlpilot.rl.export_cli", "turn a stable-baselines3 checkpoint (.zip) into an rlpilot policy file (.safetensors)"),
    "convert-policy": ("rlpilot.autopilot.policy_convert", "convert an old policy file (.pt) into a policy file (.safetensors), once"),
    "trim": ("rlpilot.trim_cli", "longitudinal trim at an airspeed: alpha, pitch, elevator, throttle, modes, holdable pitch"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(verb: str | None = None) -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rlpilot",
        description=("rlpilot: a reinforcement-learning autopilot for pure-pitch and longitudinal "
                     "flight (pitch and airspeed) you can fly in the loop."),
        epilog="Run 'rlpilot VERB --help' for a verb's options.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    for name, (module, help_text) in VERBS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == verb:
            importlib.import_module(module).configure_parser(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    verb = next((a for a in argv if not a.startswith("-")), None)
    if verb is not None and verb not in VERBS:
        print(f"rlpilot: error: expected a verb in {{{', '.join(VERBS)}}}, got {verb!r}", file=sys.stderr)
        return 2
    parser = build_parser(verb)
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    if args.verb is None:
        parser.print_help()
        return 0
    module = importlib.import_module(VERBS[args.verb][0])
    try:
        return int(module.main(args) or 0)
    except CliError as exc:
        print(f"rlpilot {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    # `python -m rlpilot.cli` runs this file as __main__; dispatch through the package module
    # so that verbs raise the same CliError class that main() catches.
    from rlpilot.cli import main as _main

    sys.exit(_main())
