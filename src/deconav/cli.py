"""The ``deconav`` command line.

    deconav scenarios                                  list the scenarios
    deconav render SCENARIO CONTROLLER --out x.gif     draw one episode (GIF or PNG)
    deconav bench sim [--json] [--quick]               simulator speed, beside IR-SIM

Bad input (unknown scenario, malformed YAML, missing or corrupt files) prints one line naming the
file and field and exits with status 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from deconav.errors import DecoNavError


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from deconav.envs.scenario import builtin_names, load_scenario

    names = builtin_names()
    width = max(len(n) for n in names)
    for name in names:
        sc = load_scenario(name)
        print(f"{name:<{width}}  {sc.description}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from deconav.evaluation.rollout import render_episode

    result = render_episode(args.scenario, args.controller, args.out, seed=args.seed)
    print(
        f"{args.out}: {args.controller} on {args.scenario} (seed {args.seed}): {result.outcome} "
        f"after {result.steps} steps, path {result.path_length:.2f} m, "
        f"return {result.episode_return:.1f}"
    )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "sim":
        from deconav.bench.sim import main

        main(as_json=args.json, quick=args.quick, peer=not args.no_peer)
        return 0
    raise DecoNavError(f"{args.what}: unknown benchmark; use 'sim'")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="deconav",
        description="Train and benchmark path planners for interior-decoration robots.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)

    r = sub.add_parser("render", help="draw one episode of a controller to a GIF or PNG")
    r.add_argument("scenario", help="built-in scenario name or scenario / map_server YAML path")
    r.add_argument("controller", help="controller: goal-seeker")
    r.add_argument("--out", required=True, help="output file, .gif (animation) or .png")
    r.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    r.set_defaults(func=_cmd_render)

    b = sub.add_parser("bench", help="measure speed")
    b.add_argument("what", choices=["sim"], help="sim: simulator env-steps/s beside IR-SIM")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--quick", action="store_true", help="shorter runs, one repeat")
    b.add_argument("--no-peer", action="store_true", help="skip the IR-SIM comparison")
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except DecoNavError as exc:
        print(f"deconav: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("deconav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
