"""The arm's command-line options (``vsdrake run --plant arm --arm ...``) and ``vsdrake tasks
arm-random``.

``--arm NAME|URDF`` (``arm6``, ``panda``, or a ``.urdf`` file with ``--arm-base-frame`` and
``--arm-flange-frame``), ``--arm-X-FC`` and ``--arm-X-WB`` (JSON 4x4 matrices, or ``[x, y,
z]`` for a translation), and ``--arm-config KEY=VALUE`` (any ``ArmConfig`` / ``ArmChecks``
setting, repeatable) become an :class:`~vsdrake.tasks.arm_spec.ArmSpec` put over the task
file's ``arm`` section (:meth:`ArmSpec.merged`).
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import yaml

from vsdrake.tasks.arm_spec import ARM_CONFIG_KEYS, ArmSpec, parse_arm_setting

__all__ = ["add_arm_arguments", "arm_spec_from_args", "check_arm_options", "add_arm_random_parser"]


def add_arm_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--arm*`` options of ``run``."""
    g = p.add_argument_group("arm (--plant arm; over the task file's arm section)")
    g.add_argument(
        "--arm",
        default=None,
        metavar="NAME|URDF",
        help="the arm: arm6 (UR5e kinematics; the default), panda (Franka Panda "
        "kinematics and limits, 7 joints) or a .urdf file (with "
        "--arm-base-frame and --arm-flange-frame; joint limits from the URDF)",
    )
    g.add_argument(
        "--arm-base-frame",
        default=None,
        metavar="FRAME",
        help="URDF frame welded to the world at --arm-X-WB",
    )
    g.add_argument(
        "--arm-flange-frame",
        default=None,
        metavar="FRAME",
        help="URDF frame the camera is welded to at --arm-X-FC",
    )
    g.add_argument(
        "--arm-X-FC",
        default=None,
        metavar="JSON",
        help="camera pose in the flange frame: a 4x4 matrix or [x, y, z] (default: "
        "0.05 m along the flange z axis)",
    )
    g.add_argument(
        "--arm-X-WB",
        default=None,
        metavar="JSON",
        help="base pose in the world: a 4x4 matrix or [x, y, z] (default identity)",
    )
    g.add_argument(
        "--arm-config",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an ArmConfig / ArmChecks setting (repeatable): " + ", ".join(ARM_CONFIG_KEYS),
    )


def _pose_option(text: str | None, option: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        value = np.array(yaml.safe_load(text), dtype=float)
    except (yaml.YAMLError, TypeError, ValueError) as err:
        raise ValueError(f"{option} {text!r}: not a matrix or vector ({err})") from None
    if value.shape == (3,):
        X = np.eye(4)
        X[:3, 3] = value
        return X
    if value.shape != (4, 4):
        raise ValueError(
            f"{option} {text!r}: expected a 4x4 matrix or [x, y, z], got shape {value.shape}"
        )
    return value


def arm_spec_from_args(args) -> ArmSpec | None:
    """The ``--arm*`` options as an :class:`ArmSpec` (None when none is given)."""
    arm = getattr(args, "arm", None)
    settings = getattr(args, "arm_config", None) or []
    given = [
        arm,
        getattr(args, "arm_base_frame", None),
        getattr(args, "arm_flange_frame", None),
        getattr(args, "arm_X_FC", None),
        getattr(args, "arm_X_WB", None),
        *settings,
    ]
    if all(x is None for x in given[:5]) and not settings:
        return None
    if arm is not None and arm.lower().endswith(".urdf"):
        if not os.path.isfile(arm):
            raise ValueError(f"--arm {arm}: no such URDF file")
        arm = os.path.abspath(arm)
    config = dict(parse_arm_setting(s) for s in settings)
    try:
        return ArmSpec(
            arm,
            args.arm_base_frame,
            args.arm_flange_frame,
            _pose_option(args.arm_X_FC, "--arm-X-FC"),
            _pose_option(args.arm_X_WB, "--arm-X-WB"),
            config,
        )
    except ValueError as err:
        raise ValueError(f"--arm options: {err}") from None


def check_arm_options(suite, config) -> None:
    """Before a run: the arm options need ``--plant arm``, and the arm (task file's section
    with the options on top) must load, with a speed limit for every joint; raises
    ``ValueError`` naming what is wrong."""
    if config.plant != "arm":
        if config.arm is not None:
            raise ValueError("--arm options need --plant arm")
        return
    from vsdrake.diagrams.arm_model import arm_limits, make_control_plant
    from vsdrake.setup.arm import arm_config_for

    arm = arm_config_for(suite, config)
    plant, _ = make_control_plant(arm)  # parses the URDF, finds the frames, checks the chain
    arm_limits(plant, arm)  # every joint's speed limit, the limits' lengths


def cmd_arm_random(args) -> int:
    """``vsdrake tasks arm-random``."""
    from vsdrake.app.paths import OutputPathError, check_output_file
    from vsdrake.tasks import save_tasks
    from vsdrake.tasks.arm_suite import arm_random_suite

    check_output_file(args.out, "--out")
    if args.reachable:
        from vsdrake.setup.arm import reachable_arm_random_suite as arm_random_suite
    if args.arm is not None and args.arm.lower().endswith(".urdf"):
        raise ValueError(
            "--arm: tasks arm-random takes a shipped arm's name (arm6, panda); "
            "give a URDF to vsdrake run --arm"
        )
    suite = arm_random_suite(
        args.n,
        args.seed,
        arm=args.arm,
        target_distance_m=(args.target_distance_min, args.target_distance_max),
        target_azimuth_deg=args.target_azimuth_deg,
        table_z=args.table_z,
        distance_m=(args.distance_min, args.distance_max),
        cone_deg=args.cone_deg,
        roll_deg=args.roll_deg,
        tilt_deg=args.tilt_deg,
        side_m=args.side,
    )
    try:
        path = save_tasks(suite, args.out)
    except OSError as err:
        raise OutputPathError(f"--out {args.out}: cannot write: {err.strerror or err}") from None
    drawn = f" (the reachable ones of {suite.meta['drawn']} drawn)" if args.reachable else ""
    print(f"wrote {len(suite)} task(s) to {path}{drawn}")
    return 0


def add_arm_random_parser(kinds) -> None:
    """``vsdrake tasks arm-random`` (a subparser of ``vsdrake tasks``)."""
    from vsdrake.diagrams.arm_description import ARMS

    a = kinds.add_parser(
        "arm-random",
        help="seeded random arm tasks, the target anywhere on the table",
        description="N random tasks for --plant arm: the arm's base at the world origin on "
        "the table; each target lies face up on the table at a distance ~ U(min, max) from the "
        "base axis, azimuth within +-(--target-azimuth-deg) of x_W, any yaw; initial and "
        "desired views as in 'tasks random' (see vsdrake.tasks.arm_suite.arm_random_suite).",
    )
    a.add_argument("--n", type=int, required=True, help="number of tasks")
    a.add_argument("--seed", type=int, default=0, help="random seed")
    a.add_argument("--out", required=True, help="task file to write (.json, .yaml)")
    a.add_argument(
        "--arm",
        choices=sorted(ARMS),
        default=None,
        help="the file's arm section (default: none, i.e. arm6)",
    )
    a.add_argument("--target-distance-min", type=float, default=0.3, help="[m] from the base axis")
    a.add_argument("--target-distance-max", type=float, default=0.75, help="[m] from the base axis")
    a.add_argument(
        "--target-azimuth-deg",
        type=float,
        default=45.0,
        help="targets within +-this of the x_W axis [deg]",
    )
    a.add_argument("--table-z", type=float, default=0.0, help="table top height [m]")
    a.add_argument(
        "--distance-min", type=float, default=0.2, help="camera distance to the target [m]"
    )
    a.add_argument("--distance-max", type=float, default=0.6, help="[m]")
    a.add_argument(
        "--cone-deg",
        type=float,
        default=65.0,
        help="half-angle of the viewing cone about the target normal [deg]",
    )
    a.add_argument(
        "--roll-deg",
        type=float,
        default=180.0,
        help="roll about the optical axis up to +-this [deg]",
    )
    a.add_argument(
        "--tilt-deg",
        type=float,
        default=10.0,
        help="largest angle of the target centroid off the optical axis [deg]",
    )
    a.add_argument("--side", type=float, default=0.06, help="target square side [m]")
    a.add_argument(
        "--reachable",
        action="store_true",
        help="keep only tasks whose initial and desired camera poses the arm reaches (its "
        "inverse kinematics, the run's first check): the first N such tasks of the seed's "
        "sequence, with their names (default: every task drawn; the run refuses the others)",
    )
    a.set_defaults(func=cmd_arm_random)
