"""Checks of the command-line input before anything runs: numeric options, exit codes.

Every numeric option of every ``vsdrake`` command is checked against one row of
:data:`NUMERIC_OPTIONS` (option as the user types it -> :class:`Bound`) by
:func:`validate_numeric_options`, so a bad value is refused with the option's name and exit
code 2 before a task runs. A new numeric option needs one new row here.

Every bound is one a physical run can have: a camera rate of 0.1 Hz to 10 kHz, speeds of
1 cm/s (or 0.01 rad/s) to 100 m/s (rad/s), distances of 1 mm to 100 m, simulated times up to
an hour, counts a machine can hold. Values outside them are mistakes (units, a typo) that would
make a run overflow or never end (``--duration 1e308``, ``--max-linear-speed 1e-300``).
:func:`document_bounds` appends each option's bound to its ``-h`` help.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from vsdrake.tasks.validation import MAX_NOISE_PX

__all__ = [
    "Bound",
    "NUMERIC_OPTIONS",
    "OptionError",
    "validate_numeric_options",
    "document_bounds",
    "EXIT_OK",
    "EXIT_TASK_FAILED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_CODES_HELP",
]

#: Exit codes of every ``vsdrake`` command.
EXIT_OK = 0  # everything ran, no task ended with status error, every output written
EXIT_TASK_FAILED = 1  # some task (or plan) ended with status error or lost an output (or
# the results stream or final file could not be written: disk full)
EXIT_BAD_INPUT = 2  # bad options, task file or paths; nothing ran
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM; finished results are kept
EXIT_CODES_HELP = (
    "exit codes: 0 every task ran without error (converged or not) and every output was "
    "written; 1 some task or plan ended with status error, or an output (log, plot, replay, "
    "the results stream or file: disk full) could not be written; 2 bad options, task file "
    "or paths, or --out is in use by another run (nothing ran); 130 interrupted (Ctrl-C, "
    "SIGTERM or SIGHUP; finished results are kept)"
)


class OptionError(ValueError):
    """A command-line option has a value it cannot have (the message names the option)."""


@dataclass(frozen=True)
class Bound:
    """Allowed values of a numeric option: finite, within ``[lo, hi]`` (``open_lo``/``open_hi``
    exclude the end), an integer if ``integer``; ``None`` (the option's "unset" default) is
    always allowed. Integers are compared exactly (a 401-digit ``--seed`` is refused, not an
    ``OverflowError``)."""

    lo: float = -math.inf
    hi: float = math.inf
    open_lo: bool = False
    open_hi: bool = False
    integer: bool = False

    def describe(self) -> str:
        """The bound in words, e.g. ``"a number > 0 and <= 100"``."""
        kind = "an integer" if self.integer else "a number"
        parts = []
        if self.lo > -math.inf:
            parts.append(f"{'>' if self.open_lo else '>='} {_number_text(self.lo)}")
        if self.hi < math.inf:
            parts.append(f"{'<' if self.open_hi else '<='} {_number_text(self.hi)}")
        return f"{kind} {' and '.join(parts)}" if parts else f"a finite {kind[2:]}"

    def allows(self, value) -> bool:
        """Whether ``value`` (a parsed option value, or ``None``) is allowed."""
        if value is None:
            return True
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if isinstance(value, float):
            if not math.isfinite(value) or (self.integer and not value.is_integer()):
                return False
        above = value > self.lo if self.open_lo else value >= self.lo
        below = value < self.hi if self.open_hi else value <= self.hi
        return above and below


def _number_text(x: float) -> str:
    """A bound as the user would type it: ``100``, ``0.001``, ``10000``; integers exactly."""
    if isinstance(x, int):
        return str(x)
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else f"{x:g}"


POSITIVE = Bound(lo=0.0, open_lo=True)
NON_NEGATIVE = Bound(lo=0.0)
FINITE = Bound()
#: Simulated or planned time [s]: at most an hour.
SECONDS = Bound(lo=0.0, hi=3600.0, open_lo=True)
#: Speeds [m/s or rad/s]: 1 cm/s (or 0.01 rad/s, 0.6 deg/s) to 100 m/s (or 100 rad/s, 16 turns
#: a second). The plan's duration grows as 1 / speed: at 0.01 rad/s a 90 deg task plans 876 s
#: of simulated time (22,000 steps at 25 Hz, 100 s of wall time measured on a shared core).
SPEED = Bound(lo=0.01, hi=100.0)
#: Camera-target distances [m]: 1 mm to 100 m (a 0.2 m target at 100 m is 1.6 px wide).
DISTANCE = Bound(lo=1e-3, hi=100.0)
#: Tasks in one file (``tasks random --n``, bench suites): what a task file can hold.
TASK_COUNT = 100_000


def _count(lo: int, hi: int) -> Bound:
    return Bound(lo=lo, hi=hi, integer=True)


#: Every numeric option of the ``vsdrake`` commands -> its allowed values.
NUMERIC_OPTIONS: dict[str, Bound] = {
    # controller and plan (plan, run, sweep)
    "--rate": Bound(lo=0.1, hi=10_000.0),  # [Hz] cameras run at 1 Hz to 10 kHz
    "--gain": Bound(lo=0.0, hi=1000.0, open_lo=True),  # [1/s] stable only below 2 x rate
    "--max-linear-speed": SPEED,
    "--max-angular-speed": SPEED,
    "--distance-guess": DISTANCE,
    "--duration": SECONDS,
    "--noise": NON_NEGATIVE,  # K's units: checked against each camera's image (cli_noise)
    "--seed": _count(0, 2**64 - 1),  # a 64-bit seed
    "--focal-error": Bound(lo=-0.5, hi=0.5, open_lo=True, open_hi=True),
    "--distortion-error": Bound(lo=-1.0, hi=1.0, open_lo=True, open_hi=True),
    "--safety-margin": Bound(lo=0.0, hi=1.0, open_hi=True),
    "--noise-px": Bound(lo=0.0, hi=MAX_NOISE_PX),
    "--still-frames": _count(1, 10_000),  # 400 s of frames at 25 Hz
    "--principal-point-error": FINITE,  # K's units: checked against each camera's image
    # run
    "--image-tolerance": Bound(lo=0.0, hi=1.0, open_lo=True),  # [rad]
    "--settle-time": Bound(lo=0.0, hi=3600.0),
    "--max-time": Bound(lo=0.0, hi=86_400.0, open_lo=True),  # a simulated day at most
    "--workers": _count(0, 1024),
    "--batch": _count(1, 10_000),
    "--task-timeout": Bound(lo=0.0, hi=604_800.0),  # [s] a week per task; 0: no timeout
    "--frame-every": _count(1, 1_000_000),
    "--camera-delay-frames": _count(0, 250),  # 10 s at 25 Hz
    # serve and station
    "--wait": Bound(lo=0.0, hi=86_400.0, open_lo=True),  # [s]
    "--watchdog-periods": _count(1, 1000),
    "--image-timeout": Bound(lo=0.0, hi=3600.0, open_lo=True),  # [s]
    "--servo-rate": Bound(lo=1.0, hi=100_000.0),  # [Hz]
    "--settle-window": SECONDS,
    "--settle-sigma": Bound(lo=0.0, hi=100.0, open_lo=True),
    "--converged-position-m": Bound(lo=0.0, hi=100.0, open_lo=True),
    "--converged-relative": Bound(lo=0.0, hi=1.0),
    "--converged-rotation-deg": Bound(lo=0.0, hi=180.0, open_lo=True),
    # plan
    "--samples": _count(2, 100_000),
    "--auxiliary-offset": Bound(lo=-10.0, hi=10.0),  # [m] a camera move (0 refused: photos)
    # tasks random (the ranges of vsdrake.tasks.suites.random_suite)
    "--n": _count(1, TASK_COUNT),
    "--max-tries": _count(1, 1_000_000),
    "--distance-min": DISTANCE,
    "--distance-max": DISTANCE,
    "--cone-deg": Bound(lo=0.0, hi=90.0, open_hi=True),
    "--roll-deg": Bound(lo=0.0, hi=180.0),
    "--tilt-deg": Bound(lo=0.0, hi=90.0, open_hi=True),
    "--tilt-min-deg": Bound(lo=0.0, hi=90.0, open_hi=True),
    "--margin": Bound(lo=0.0, hi=0.5, open_hi=True),
    "--pixel-size": POSITIVE,  # checked against the image by CameraModel (1 to 1e5 pixels)
    "--camera-noise-px": Bound(lo=0.0, hi=MAX_NOISE_PX),
    "--focal-px": Bound(lo=1.0, hi=1e6),  # [px] checked against the image by CameraModel
    "--distortion": Bound(lo=-1000.0, hi=1000.0),  # plumb_bob; CameraModel refuses a fold
    # tasks arm-random (the ranges of vsdrake.tasks.arm_suite.arm_random_suite)
    "--target-distance-min": Bound(lo=0.0, hi=10.0),  # [m] from the base axis
    "--target-distance-max": Bound(lo=0.0, hi=10.0),
    "--target-azimuth-deg": Bound(lo=0.0, hi=180.0),
    "--table-z": Bound(lo=-10.0, hi=10.0),  # [m] table top height in the world
    "--side": DISTANCE,  # [m] the target square's side
    # detect (AprilTag's quad_decimate: 1 is full resolution; beyond 8 a tag of 80 px is lost)
    "--decimate": Bound(lo=1.0, hi=8.0),
    # bench
    "--repeats": _count(1, 1000),
    "--sim-time": SECONDS,
    "--throughput-tasks": _count(0, TASK_COUNT),
    "--render-frames": _count(0, 100_000),
    "--suite-tasks": _count(0, TASK_COUNT),
    "--batch-sizes": _count(1, 10_000),
}


def _dest(option: str) -> str:
    return option.lstrip("-").replace("-", "_")


def _values(option: str, value) -> list:
    if isinstance(value, str):  # a grid of values (`vsdrake sweep`): "0,0.5,1"
        try:
            return [float(x) for x in value.split(",")]
        except ValueError:
            raise OptionError(
                f"{option}: expected comma-separated numbers, got {value!r}") from None
    if isinstance(value, list | tuple):  # nargs="+"
        return list(value)
    return [value]


def validate_numeric_options(args, table: dict[str, Bound] | None = None) -> None:
    """Refuse any value of ``args`` outside its row of ``table``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options; options the command does not have are skipped.
    table : dict of str to Bound, optional
        Option -> bound (default :data:`NUMERIC_OPTIONS`).

    Raises
    ------
    OptionError
        Naming the option, its bound and the value.
    """
    for option, bound in (NUMERIC_OPTIONS if table is None else table).items():
        dest = _dest(option)
        if not hasattr(args, dest):
            continue
        value = getattr(args, dest)
        values = _values(option, value)
        bad = [v for v in values if not bound.allows(v)]
        if bad:
            what = f"{bound.describe()} (each value)" if len(values) > 1 else bound.describe()
            text = str(value)
            shown = text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"
            raise OptionError(f"{option} must be {what}, got {shown}")


def document_bounds(parser: argparse.ArgumentParser,
                    table: dict[str, Bound] | None = None) -> None:
    """Append each numeric option's bound to its help, in ``parser`` and all its subcommands.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``vsdrake`` parser (after every subcommand is added).
    table : dict of str to Bound, optional
        Option -> bound (default :data:`NUMERIC_OPTIONS`).
    """
    table = NUMERIC_OPTIONS if table is None else table
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                document_bounds(sub, table)
            continue
        bound = next((table[o] for o in action.option_strings if o in table), None)
        if bound is None or action.help == argparse.SUPPRESS:
            continue
        text = f"allowed: {bound.describe()}"
        if text not in (action.help or ""):
            action.help = f"{action.help}; {text}" if action.help else text
