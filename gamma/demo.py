"""``gamma demo``: the README's first command.

1. The fusion demo on the embedded synthetic multi-view stream (``gamma fusion-demo``).
2. The shipped learned policies on Fetch (trained with ``gamma train``, gamma.rl): GAMMA, its
   ablation without fusion, the reachability-only baseline and the Habitat-style depth-only
   baseline, each a DAgger warm start and PPO with the same budget; their warm starts' rounds
   and training curves, drawn from the shipped logs.
3. A small end-to-end evaluation in the simulator (``gamma eval``): the four policies
   (deterministic: the Gaussian's mean) beside the servo teacher GAMMA was warm-started from,
   on held-out episodes (from episode ``DEMO_FIRST_EPISODE`` = 200 on: 0-199 have been tuned
   on) of Fetch's v2 non-cluttered and cluttered sets (objects no training scene holds), with
   the oracle detector; it prints the table with paired comparisons and writes the figures. The
   sense-plan-act and privileged rows (10-20 s an episode) are left to ``gamma eval``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gamma.eval import command as eval_command
from gamma.eval.settings import EvalSettings
from gamma.outputs import folder_problem

#: The learned rows of the demo, each with a checkpoint shipped for Fetch.
DEMO_LEARNED = ["gamma", "gamma-nofusion", "reachmm", "hb"]
DEMO_METHODS = [*DEMO_LEARNED, "servo"]
#: The demo's first evaluation episode: the first one not tuned on.
DEMO_FIRST_EPISODE = 200


@dataclass
class DemoArgs:
    """Options of ``gamma demo``."""

    out: Path = Path("out")
    """Output folder."""
    episodes: int = 30
    """Episodes per set in the evaluation (held-out: from episode 200 on)."""
    workers: int = 0
    """Processes (0: one per CPU core)."""
    skip_eval: bool = False
    """Only the fusion demo and the shipped policies' training."""


def check(args: DemoArgs) -> str | None:
    """The first problem with a ``gamma demo`` command line (one line), None when it can run;
    creates nothing."""
    from gamma.sim.episodes import available_size

    size = min(available_size("fetch", kind) for kind in ("noncluttered", "cluttered")) \
        - DEMO_FIRST_EPISODE
    if not 1 <= args.episodes <= size:
        return f"--episodes: expected 1 .. {size}, got {args.episodes}"
    if args.workers < 0:
        return f"--workers: expected >= 0 (0: one per core), got {args.workers}"
    return folder_problem(args.out) or folder_problem(args.out / "eval", "--out (its eval/)")


def run(args: DemoArgs) -> int:
    from gamma.fusion import demo as fusion_demo

    print("== 1. online grasp fusion on a synthetic multi-view stream ==")
    fusion_demo.fusion_demo(args.out, seed=0, frames=30, seeds=20)
    from gamma.rl.agent import default_checkpoint
    from gamma.rl.curves import plot_runs, plot_training, read_log
    from gamma.rl.train import LOG, WARM_START_LOG

    print("\n== 2. the shipped learned policies (Fetch): training ==")
    logs = {}
    for method in DEMO_LEARNED:
        ckpt = default_checkpoint(method, "fetch")
        warm = ckpt.parent / WARM_START_LOG
        rounds = [r for r in read_log(warm) if "round" in r] if warm.exists() else []
        rows = logs[method] = read_log(ckpt.parent / LOG)
        last = rows[-20:]
        n = sum(r["episodes"] for r in last)
        sr = sum((r["grasp_sr"] or 0) * r["episodes"] for r in last) / max(n, 1)
        dagger = ", ".join(f"{100 * (r['grasp_sr'] or 0):.0f}%" for r in rounds)
        print(f"{method}: {rows[-1]['env_steps']:,} env steps in "
              f"{rows[-1]['wall_seconds'] / 60:.0f} min ({ckpt.parent}); GraspSR of the "
              f"training episodes: DAgger rounds {dagger or '-'} (round 0: the teacher "
              f"acting), last {n} PPO episodes {100 * sr:.1f}%")
        if method == "gamma":
            png = plot_training(rows, args.out / "training_curves.png",
                                warm_start=warm if warm.exists() else None,
                                title=f"gamma, fetch non-cluttered training episodes "
                                      f"({ckpt.parent})")
            print(f"  curves: {png}")
    png = plot_runs(logs, args.out / "training_methods.png",
                    title="the shipped Fetch policies after their warm starts (PPO updates; "
                          "each return is of its method's own reward)")
    print(f"the {len(logs)} runs side by side: {png}")
    if args.skip_eval:
        return 0
    print("\n== 3. end-to-end evaluation in the simulator ==")
    return eval_command.run_request(eval_command.EvalRequest(
        methods=list(DEMO_METHODS), robots=["fetch"],
        episodes=(DEMO_FIRST_EPISODE, DEMO_FIRST_EPISODE + args.episodes),
        settings=EvalSettings(workers=args.workers), out=args.out / "eval"))
