"""The ``deconav`` command line.

    deconav scenarios                                  list the scenarios
    deconav train SCENARIO --algo ppo-s [--steps N]    train a PPO-family (or --algo ddpg) policy
    deconav imitate SCENARIO --teacher predictive      DAgger: a policy imitates a controller
    deconav eval SCENARIO RUN_DIR [--episodes N]       evaluate on a seeded episode suite
    deconav render SCENARIO CONTROLLER --out x.gif     draw one episode (GIF or PNG)
    deconav reproduce [--quick] [--out DIR]            the paper's experiments and report
    deconav sweep SPEC.yaml [--backend ray]            a grid of runs, one summary table
    deconav tune SCENARIO --algo A SPEC.yaml           Ray Tune + ASHA search, best config
    deconav bench sim|train [--json] [--quick]         speed, beside IR-SIM / Stable-Baselines3
    deconav import-map FILE.ifc|FILE.dxf --out DIR     a building storey or CAD plan to a scenario
    deconav sites [--seed S] [--grid 4x4] --out x.png  contact sheet of generated floors
    deconav export MODEL --out policy.onnx             the policy as an ONNX graph
    deconav ros-node MODEL                             drive a ROS 1 robot (/scan, /odom -> /cmd_vel)
    deconav ros-sim SCENARIO                           the simulator as a ROS 1 robot

Bad input (unknown scenario, malformed YAML, missing or corrupt files) prints one line naming the
file and field and exits with status 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from deconav.cli_args import (
    MAX_EPISODES,
    MAX_WORKERS,
    count_arg,
    output_dir_arg,
    output_file_arg,
    seed_arg,
)
from deconav.errors import DecoNavError
from deconav.outputs import check_output


class _ControllerHelp(argparse.HelpFormatter):
    """Help that names the registered controllers (``{controllers}``), read from the registry
    only when help is shown: importing it loads the simulator, which a plain command need not."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = super()._get_help_string(action)
        if text and "{controllers}" in text:
            from deconav.evaluation.rollout import CONTROLLERS

            text = text.replace("{controllers}", ", ".join(sorted(CONTROLLERS)))
        return text


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from deconav.envs.scenario import builtin_names, load_scenario

    names = builtin_names()
    width = max(len(n) for n in names)
    for name in names:
        sc = load_scenario(name)
        print(f"{name:<{width}}  {sc.description}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from deconav.agents.config import parse_overrides, train_config
    from deconav.agents.run import run_algo
    from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT

    use_ddpg = args.algo == "ddpg" or bool(args.resume and run_algo(args.resume) == "ddpg")
    if use_ddpg:
        from deconav.agents.ddpg import train
    else:
        from deconav.agents.ppo import train

    overrides = parse_overrides(args.set)
    if args.resume:
        if args.config or overrides or args.seed is not None or args.out:
            raise DecoNavError(
                "--resume continues a run with its own config; drop --config/--set/--seed/--out"
            )
        out, cfg, resume = args.resume, None, True
        if args.scenario is None:
            args.scenario = _run_scenario(args.resume)
    else:
        if args.scenario is None:
            raise DecoNavError("train: give a SCENARIO (or --resume DIR)")
        if args.seed is not None:
            overrides["seed"] = args.seed
        if args.steps is not None:
            overrides["total_steps"] = args.steps
        cfg = train_config(args.algo, args.config, overrides)
        out = args.out or f"runs/{_stem(args.scenario)}-{args.algo}-s{cfg.seed}"
        check_output(out, directory=True)
        resume = False
    result = train(
        args.scenario, cfg, out, resume=resume, progress=not args.quiet,
        total_steps=args.steps if resume else None,
    )  # fmt: skip
    ev = result.final_eval
    status = "interrupted, resume with --resume" if result.interrupted else "done"
    line = f"{result.out}: {status} at step {result.global_step:,} ({result.wall_time:.0f} s)"
    if ev is not None:
        line += (
            f"; eval success {ev.rate(SUCCESS):.0%}, collision {ev.rate(COLLISION):.0%}, "
            f"timeout {ev.rate(TIMEOUT):.0%} on {len(ev.outcome)} episodes"
        )
    print(line)
    return 0


def _cmd_imitate(args: argparse.Namespace) -> int:
    import functools

    from deconav.agents.config import parse_overrides, train_config
    from deconav.agents.imitation import ImitationConfig, imitate
    from deconav.evaluation.rollout import CONTROLLERS, check_controller_options

    if args.teacher not in CONTROLLERS:
        raise DecoNavError(
            f"{args.teacher}: --teacher: unknown controller; use one of {', '.join(sorted(CONTROLLERS))}"
        )
    options = check_controller_options(args.teacher, parse_overrides(args.teacher_option))
    teacher = functools.partial(CONTROLLERS[args.teacher], **options)
    name = " ".join([args.teacher, *(f"{k}={v}" for k, v in options.items())])
    if args.resume:
        out, cfg, icfg = args.resume, None, None
        if args.scenario is None:
            args.scenario = _run_scenario(args.resume)
    else:
        if args.scenario is None:
            raise DecoNavError("imitate: give a SCENARIO (or --resume DIR)")
        cfg = train_config(args.algo, args.config, parse_overrides(args.set))
        icfg = ImitationConfig(
            rounds=args.rounds, episodes_per_round=args.episodes, seed=args.seed,
            workers=args.workers, epochs=args.epochs,
        )  # fmt: skip
        out = args.out or f"runs/{_stem(args.scenario)}-imitate-{args.teacher}-s{args.seed}"
        check_output(out, directory=True)
    result = imitate(args.scenario, teacher, cfg, icfg, out, name, resume=bool(args.resume))
    print(
        f"{result.out}: {result.rounds_done} rounds, {result.samples:,} labelled states, best eval "
        f"success {result.best_eval:.0%} ({result.wall_time:.0f} s); start PPO from it with "
        f"--set init_model={result.out}/best.pt"
    )
    return 0


def _run_scenario(run_dir: str) -> str:
    """The scenario a run directory was trained on, from its ``config.yaml``."""
    from deconav.agents.run import run_scenario

    return run_scenario(run_dir)


def _stem(scenario: str) -> str:
    from pathlib import Path

    return Path(scenario).stem if scenario.endswith((".yaml", ".yml")) else scenario


def _shield_options(args: argparse.Namespace) -> dict | None:
    """``--shield`` / ``--shield-option``: None (no shield) or the shield's keyword arguments."""
    from deconav.agents.config import parse_overrides
    from deconav.evaluation.rollout import check_shield_options

    if not args.shield and not args.shield_option:
        return None
    return check_shield_options(parse_overrides(args.shield_option))


def _shield_flags(args: argparse.Namespace) -> str:
    """The shield flags as given, for the command a report shows."""
    if _shield_options(args) is None:
        return ""
    return " --shield" + "".join(f" --shield-option {o}" for o in args.shield_option or [])


def _add_shield_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--shield",
        action="store_true",
        help="veto a trained policy's actions that a 2 s space-time search around the map and "
        "the tracked moving obstacles finds fatal (docs/training.md, Safety shield)",
    )
    parser.add_argument(
        "--shield-option",
        action="append",
        metavar="KEY=VALUE",
        help="shield setting (implies --shield): horizon, beam, growth, margin",
    )


def _cmd_eval(args: argparse.Namespace) -> int:
    import json

    from deconav.evaluation.evaluate import evaluate, format_summary

    shield = _shield_options(args)
    result = evaluate(
        args.scenario,
        args.controller,
        episodes=args.episodes,
        seed=args.seed,
        shield=shield,
        workers=args.workers,
    )
    summary = result.summary()
    if args.report:
        from deconav.evaluation.report import write_report

        command = (
            f"deconav eval {args.scenario} {args.controller} --episodes {args.episodes} "
            f"--seed {args.seed}{_shield_flags(args)}"
            + (f" --workers {args.workers}" if args.workers > 1 else "")
            + f" --report {args.report}"
        )
        write_report(result, args.report, command)
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from deconav.evaluation.rollout import render_episode

    shield = _shield_options(args)
    result = render_episode(args.scenario, args.controller, args.out, seed=args.seed, shield=shield)
    who = args.controller + (" (shielded)" if shield is not None else "")
    print(
        f"{args.out}: {who} on {args.scenario} (seed {args.seed}): {result.outcome} "
        f"after {result.steps} steps, path {result.path_length:.2f} m, "
        f"return {result.episode_return:.1f}"
    )
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from deconav.evaluation.reproduce import PROFILES, reproduce

    profile = "quick" if args.quick else args.profile
    if profile not in PROFILES:
        raise DecoNavError(f"--profile {profile}: unknown; use one of {', '.join(PROFILES)}")
    out = args.out or f"out/reproduce-{profile}"
    check_output(out, directory=True)
    if args.generalist is not None:
        from deconav.evaluation.reproduce import check_generalist

        check_generalist(args.generalist)  # before any cluster is contacted
    with _backend(args) as backend:
        reproduce(profile, out, backend=backend, generalist=args.generalist)
    return 0


def _backend(args: argparse.Namespace):
    """The job backend of ``--backend``/``--address``/``--workers``, closed on exit."""
    import contextlib

    from deconav.evaluation.backends import make_backend

    backend = make_backend(args.backend, workers=args.workers, address=args.address)
    return contextlib.closing(backend)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from deconav.evaluation.sweep import load_spec, sweep

    load_spec(args.spec)  # a malformed spec fails before any cluster is contacted
    with _backend(args) as backend:
        sweep(args.spec, args.out or f"out/sweep-{_stem(args.spec)}", backend)
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from deconav.evaluation.tuning import tune

    tune(args.scenario, args.algo, args.spec, args.out or f"out/tune-{_stem(args.scenario)}-"
         f"{args.algo}", address=args.address, workers=args.workers)  # fmt: skip
    return 0


def _add_backend_arguments(parser: argparse.ArgumentParser, workers_help: str) -> None:
    parser.add_argument("--workers", **_WORKERS, default=2, help=workers_help)
    parser.add_argument(
        "--backend", default="local", help="local (processes here, default) or ray (Ray tasks)"
    )
    parser.add_argument(
        "--address",
        help="with --backend ray: the cluster, auto or HOST:PORT (default: start Ray here with "
        "--workers CPUs; docs/cluster.md)",
    )


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "sim":
        from deconav.bench.sim import main

        main(as_json=args.json, quick=args.quick, peer=not args.no_peer, busy=not args.no_busy)
        return 0
    if args.what == "train":
        from deconav.bench.train import main as train_main

        train_main(
            as_json=args.json, quick=args.quick, peer=not args.no_peer, busy=not args.no_busy
        )
        return 0
    raise DecoNavError(f"{args.what}: unknown benchmark; use 'sim' or 'train'")


def _cmd_sites(args: argparse.Namespace) -> int:
    from deconav.evaluation.site_sheet import contact_sheet, parse_grid

    grid = parse_grid(args.grid)
    out, ms = contact_sheet(args.scenario, args.seed, grid, args.out)
    n = grid[0] * grid[1]
    print(f"{out}: {n} layouts of {args.scenario}, seeds {args.seed}..{args.seed + n - 1}; "
          f"median {ms:.0f} ms of CPU to generate one")  # fmt: skip
    return 0


def _cmd_import_map(args: argparse.Namespace) -> int:
    from deconav.buildings.command import import_map

    print(
        import_map(
            args.file, args.out, storey=args.storey, cut_height=args.cut_height,
            resolution=args.resolution, margin=args.margin, layers=args.layers, units=args.units,
            wall_thickness=args.wall_thickness, room_layer=args.room_layer, name=args.name,
        )
    )  # fmt: skip
    return 0


class _Parser(argparse.ArgumentParser):
    """Usage errors on one line (``deconav train: error: argument --seed: ...``), status 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


_SEED = {"type": seed_arg, "metavar": "SEED"}
_WORKERS = {"type": count_arg(MAX_WORKERS, "--workers"), "metavar": "N"}


def _cmd_export(args: argparse.Namespace) -> int:
    from deconav.deploy.export import export_onnx

    meta = export_onnx(args.model, args.out, scenario=args.scenario)
    print(f"{args.out}: {meta['obs_dim']} observation values -> {meta['action_type']} action")
    return 0


def _cmd_ros_node(args: argparse.Namespace) -> int:
    from deconav.deploy.ros import run_node

    return run_node(args.model, args.scenario, backend=args.backend)


def _cmd_ros_sim(args: argparse.Namespace) -> int:
    from deconav.deploy.ros import run_sim

    return run_sim(
        args.scenario, episodes=args.episodes, seed=args.seed, out=args.out, beams=args.beams,
        cmd_timeout=args.cmd_timeout,
    )  # fmt: skip


def _add_deploy_commands(sub) -> None:
    x = sub.add_parser("export", help="write a trained policy as an ONNX graph")
    x.add_argument("model", help="run directory or model file")
    x.add_argument("--out", required=True, help="output file, .onnx")
    x.add_argument("--scenario", help="scenario of the observation's scales (default: the model's)")
    x.set_defaults(func=_cmd_export)
    n = sub.add_parser("ros-node", help="drive a ROS 1 robot with a trained policy")
    n.add_argument("model", help="run directory, model file or exported .onnx")
    n.add_argument("--scenario", help="the map and scales (default: the model's scenario)")
    n.add_argument("--backend", default="auto", help="auto, torch or onnx")
    n.set_defaults(func=_cmd_ros_node)
    s = sub.add_parser("ros-sim", help="the simulator as a ROS 1 robot (/scan, /odom, /tf, /clock)")
    s.add_argument("scenario", help="built-in scenario name or scenario YAML path")
    s.add_argument(
        "--episodes", type=count_arg(MAX_EPISODES, "--episodes"), default=20,
        help="episodes, then exit (default 20)",
    )  # fmt: skip
    s.add_argument("--seed", **_SEED, default=0, help="suite seed: episode k has seed S + k")
    s.add_argument("--out", help="write the episodes' outcomes to this JSON file")
    s.add_argument("--beams", type=int, help="scan rays over the circle (default: the scenario's)")
    s.add_argument(
        "--cmd-timeout", type=float, default=2.0,
        help="wall seconds to wait for the command answering a scan (then zero; default 2)",
    )  # fmt: skip
    s.set_defaults(func=_cmd_ros_sim)


def _add_map_commands(sub) -> None:
    """``scenarios``, ``sites`` and ``import-map``: the worlds to drive in."""
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)

    st = sub.add_parser("sites", help="contact sheet of a site scenario's layouts (PNG)")
    st.add_argument(
        "--scenario", default="site-dynamic", help="site scenario (default site-dynamic)"
    )
    st.add_argument("--seed", **_SEED, default=0, help="first layout seed (default 0)")
    st.add_argument("--grid", default="4x4", help="COLSxROWS layouts (default 4x4)")
    st.add_argument("--out", required=True, help="output PNG")
    st.set_defaults(func=_cmd_sites)

    im = sub.add_parser(
        "import-map", help="an IFC storey or a DXF plan to a map_server map and a scenario"
    )
    im.add_argument("file", help="building model (.ifc) or CAD drawing (.dxf)")
    im.add_argument("--out", required=True, help="directory for map.yaml, map.pgm, scenario.yaml")
    im.add_argument("--storey", help="IFC: storey name or index, lowest first (default 0)")
    im.add_argument(
        "--cut-height", type=float, default=1.0, help="IFC: section height above the floor, m"
    )
    im.add_argument("--resolution", type=float, default=0.05, help="cell size, m (default 0.05)")
    im.add_argument("--margin", type=float, default=0.5, help="free border, m (default 0.5)")
    im.add_argument("--layers", help="DXF: obstacle layers, comma-separated (WALLS,COLUMNS)")
    im.add_argument("--units", help="DXF: drawing unit m, cm, mm, in or ft (default $INSUNITS)")
    im.add_argument(
        "--wall-thickness", type=float, default=0.15, help="DXF: width of wall lines, m"
    )
    im.add_argument("--room-layer", help="DXF: layer of closed room outlines named by text")
    im.add_argument("--name", help="scenario name (default from the file and storey)")
    im.set_defaults(func=_cmd_import_map)


def _add_learning_commands(sub) -> None:
    """``train`` and ``imitate``."""
    t = sub.add_parser("train", help="train a PPO-family or DDPG policy")
    t.add_argument(
        "scenario",
        nargs="?",
        help="built-in scenario name or scenario / map_server YAML path (with --resume: the run's)",
    )
    t.add_argument("--algo", default="ppo-s", help="ppo, ppo-s, ppo-sc, ppo-sa, ppo-sca or ddpg")
    t.add_argument(
        "--steps",
        type=count_arg(10**12, "--steps"),
        help="environment steps (default: the config's)",
    )
    t.add_argument("--seed", **_SEED, help="run seed (default 0)")
    t.add_argument("--config", help="YAML file of hyperparameters (over the variant's)")
    t.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one field")
    t.add_argument(
        "--out", type=output_dir_arg, help="run directory (default runs/SCENARIO-ALGO-sSEED)"
    )
    t.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its checkpoint")
    t.add_argument("--quiet", action="store_true", help="no progress output")
    t.set_defaults(func=_cmd_train)

    im = sub.add_parser(
        "imitate",
        help="DAgger: a PPO-family policy imitates a controller",
        formatter_class=_ControllerHelp,
    )
    im.add_argument(
        "scenario", nargs="?", help="scenario name or YAML path (with --resume: the run's)"
    )
    im.add_argument(
        "--teacher", default="predictive", help="one of {controllers} (default predictive)"
    )
    im.add_argument(
        "--teacher-option", action="append", metavar="KEY=VALUE",
        help="keyword argument of the teacher, e.g. beam=250",
    )  # fmt: skip
    im.add_argument("--algo", default="ppo-sca", help="variant whose networks the student has")
    im.add_argument("--config", help="YAML file of the student's hyperparameters")
    im.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one field")
    im.add_argument(
        "--rounds", type=count_arg(1000, "--rounds"), default=6, help="DAgger rounds (default 6)"
    )
    im.add_argument(
        "--episodes", type=count_arg(MAX_EPISODES, "--episodes"), default=100,
        help="episodes per round (default 100)",
    )  # fmt: skip
    im.add_argument("--workers", **_WORKERS, default=2, help="collection processes (default 2)")
    im.add_argument(
        "--epochs", type=count_arg(10_000, "--epochs"), default=8,
        help="fit passes per round (default 8)",
    )  # fmt: skip
    im.add_argument("--seed", **_SEED, default=0, help="seed (default 0)")
    im.add_argument(
        "--out", type=output_dir_arg,
        help="run directory (default runs/SCENARIO-imitate-TEACHER-sSEED)",
    )  # fmt: skip
    im.add_argument("--resume", metavar="DIR", help="continue the run in DIR after its last round")
    im.set_defaults(func=_cmd_imitate)


def _add_evaluation_commands(sub) -> None:
    """``eval`` and ``render``."""
    e = sub.add_parser(
        "eval",
        help="evaluate a controller on a seeded episode suite",
        formatter_class=_ControllerHelp,
    )
    e.add_argument("scenario", help="built-in scenario name or scenario / map_server YAML path")
    e.add_argument(
        "controller",
        help="run directory, model file, or one of {controllers}",
    )
    e.add_argument(
        "--episodes", type=count_arg(MAX_EPISODES, "--episodes"), default=1000,
        help="episodes (default 1000)",
    )  # fmt: skip
    e.add_argument("--seed", **_SEED, default=0, help="suite seed: episode k has seed S + k")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument(
        "--report", type=output_file_arg(), metavar="FILE.md", help="also write a Markdown report"
    )
    e.add_argument(
        "--workers",
        **_WORKERS,
        default=1,
        help="processes for planners and shielded policies, which step one env at a time "
        "(same results; default 1)",
    )
    _add_shield_arguments(e)
    e.set_defaults(func=_cmd_eval)

    r = sub.add_parser(
        "render",
        help="draw one episode of a controller to a GIF or PNG",
        formatter_class=_ControllerHelp,
    )
    r.add_argument("scenario", help="built-in scenario name or scenario / map_server YAML path")
    r.add_argument(
        "controller",
        help="run directory, model file, or one of {controllers}",
    )
    r.add_argument(
        "--out", required=True, type=output_file_arg(".gif", ".png"),
        help="output file, .gif (animation) or .png",
    )  # fmt: skip
    r.add_argument("--seed", **_SEED, default=0, help="episode seed (default 0)")
    _add_shield_arguments(r)
    r.set_defaults(func=_cmd_render)


def _add_experiment_commands(sub) -> None:
    """``reproduce``, ``sweep``, ``tune`` and ``bench``."""
    rp = sub.add_parser("reproduce", help="the paper's experiments: train, evaluate, report")
    rp.add_argument("--quick", action="store_true", help="the quick profile (under 15 minutes)")
    rp.add_argument("--profile", default="full", help="full (default), quick or smoke (CI)")
    rp.add_argument(
        "--out", type=output_dir_arg, help="output directory (default out/reproduce-PROFILE)"
    )
    rp.add_argument(
        "--generalist",
        help="model directory of the generalisation section's policy (default "
        "models/sites/generalist when the checkout has it)",
    )
    _add_backend_arguments(rp, "parallel jobs of the local backend (default 2)")
    rp.set_defaults(func=_cmd_reproduce)

    sw = sub.add_parser("sweep", help="a grid of runs over scenarios, variants, seeds, --set")
    sw.add_argument("spec", help="sweep spec YAML (docs/cluster.md)")
    sw.add_argument("--out", type=output_dir_arg, help="output directory (default out/sweep-SPEC)")
    _add_backend_arguments(sw, "parallel jobs of the local backend (default 2)")
    sw.set_defaults(func=_cmd_sweep)

    tu = sub.add_parser("tune", help="hyperparameter search with Ray Tune and ASHA")
    tu.add_argument("scenario", help="built-in scenario name or scenario YAML path")
    tu.add_argument("spec", help="search spec YAML: budget and search space (docs/cluster.md)")
    tu.add_argument("--algo", default="ppo-s", help="variant to tune (default ppo-s)")
    tu.add_argument(
        "--out", type=output_dir_arg, help="output directory (default out/tune-SCENARIO-ALGO)"
    )
    tu.add_argument("--workers", **_WORKERS, default=2, help="CPUs of a Ray started here")
    tu.add_argument("--address", help="Ray cluster: auto or HOST:PORT (default: start one here)")
    tu.set_defaults(func=_cmd_tune)

    b = sub.add_parser("bench", help="measure speed")
    b.add_argument(
        "what", help="sim: simulator env-steps/s beside IR-SIM; train: PPO beside SB3 PPO"
    )
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--quick", action="store_true", help="shorter runs, one repeat")
    b.add_argument("--no-peer", action="store_true", help="skip the peer (IR-SIM / SB3)")
    b.add_argument("--no-busy", action="store_true", help="skip the rates beside one busy process")
    b.set_defaults(func=_cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="deconav",
        description="Train and benchmark path planners for interior-decoration robots.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    _add_map_commands(sub)
    _add_learning_commands(sub)
    _add_evaluation_commands(sub)
    _add_experiment_commands(sub)
    _add_deploy_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    # ROS remappings and private parameters (name:=value) are rospy's, read from sys.argv.
    argv = [a for a in (sys.argv[1:] if argv is None else argv) if ":=" not in a]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a usage error (printed on one line) or --help
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return args.func(args)
    except DecoNavError as exc:
        print(f"deconav: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("deconav: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(
            "deconav: error: out of memory; use a smaller map, fewer beams, discs or "
            "environments (docs/limits.md)",
            file=sys.stderr,
        )
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
