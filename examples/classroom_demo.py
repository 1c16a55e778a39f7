"""A five-minute classroom demo of reward design, on a laptop's CPU.

An MCTS searcher (RF-Agent's) has the offline designer write cartpole-swingup rewards; each
is trained with PPO while the live view shows the search; the best reward's policy is then
filmed beside a policy trained on the task's own reward, and the report shows the tree with
that video. Run it from the repository root:

    python examples/classroom_demo.py

and open the report it names. ``--budget`` and ``--frames`` make it shorter or longer.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import agents
from rf_gym.lab import RunConfig, run_search
from rf_gym.lab.report import write_report
from rf_gym.lab.watch import video_of_node

WHERE_TO_LOOK = """
Where to look:
  {report}
    - the tree: each circle a reward the designer wrote, its colour the score PPO reached
      with it (dark: the run's worst, yellow: its best); click one to read its design
      thought, its code, the diff against its parent and its training curves;
    - at the top, the video: on the left the policy trained on the best reward, on the
      right one trained on cartpole-swingup's own reward, for as long. Each frame shows the
      task's score so far and what the designed reward paid at that step, term by term.
      Does the designed reward swing the pole up, or did it find a way to be paid without?
  {video}
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=8, help="rewards to write and train")
    parser.add_argument("--frames", type=int, default=150_000,
                        help="training frames per reward (the task's own default is 600,000)")
    parser.add_argument("--run-dir", type=Path, default=Path("runs/classroom"))
    parser.add_argument("--steps", type=int, default=None,
                        help="control steps filmed (default: a whole episode)")
    parser.add_argument("--size", type=int, nargs=2, default=(320, 240),
                        metavar=("WIDTH", "HEIGHT"), help="pixels of each video panel")
    parser.add_argument("--no-progress", dest="progress", action="store_false",
                        help="no live view (for logs)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    cfg = RunConfig.of(task="cartpole-swingup", agent="mcts", budget=args.budget, seed=0,
                       frames_per_candidate=args.frames, reeval_seeds=0, workers=2,
                       run_dir=args.run_dir, overwrite=True)
    summary = run_search(cfg, agents.make("mcts", seed=0), progress=args.progress)
    if summary["best"] is None:
        print("no reward trained successfully; nothing to film")
        return 1
    print(f"best: node {summary['best']['id']}, score {summary['best']['score']:.1f}; "
          "filming it beside the task's own reward")
    own = cfg.folder() / "candidates" / f"{summary['best']['id']:04d}" / "video.mp4"
    video = video_of_node(cfg.folder(), out=own, beside="native", width=args.size[0],
                          height=args.size[1], steps=args.steps)
    report = write_report(cfg.folder())
    print(f"done in {time.perf_counter() - start:.0f} s")
    print(WHERE_TO_LOOK.format(report=report, video=video.path))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
