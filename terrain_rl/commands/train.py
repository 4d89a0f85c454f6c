"""``terrain-rl train --config CONFIG.yaml [--timesteps N] [--out runs/NAME] [--resume CKPT.zip | --init-weights
POLICY.npz]``: PPO training."""

from __future__ import annotations


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("train", help="train a PPO rover policy on RoverGrid-v0 or -v1, or fine-tune one in "
                              "RoverMujoco-v0 (stable-baselines3)",
                              description="Train PPO (MultiInputPolicy with a small CNN) on the natively batched "
                                          "RoverGrid env, as an RL-Zoo-style YAML config says. Writes the best "
                                          "model (validation seeds), checkpoints, TensorBoard logs and "
                                          "train.json under --out.")
    p.add_argument("--config", required=True, help="YAML config, e.g. experiments/configs/ppo_rovergrid.yaml")
    p.add_argument("--timesteps", type=int, default=None, help="override the config's n_timesteps")
    p.add_argument("--out", default=None, help="output folder (default runs/<config name>)")
    p.add_argument("--resume", default=None, help="continue from a checkpoint .zip (same observation space; "
                   "needs --trust-pickle: SB3 unpickles it)")
    p.add_argument("--init-weights", default=None, help="start from a weights-only policy .npz (e.g. a "
                   "grid-trained best_policy.npz, fine-tuned in RoverMujoco-v0); same spaces and network")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow --resume to unpickle an SB3 .zip (which can run code hidden in it): only your own")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..rl.config import load_config
    from ..rl.train import train

    config = load_config(args.config)
    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    summary = train(config, out, timesteps=args.timesteps, resume=args.resume, progress_bar=not args.no_progress,
                    verbose=args.verbose, trust_pickle=args.trust_pickle, init_weights=args.init_weights)
    # SB3's process-per-env wrapper does not time its envs
    share = ("the env's share not measured" if summary["env_share"] is None
             else f"{summary['env_share']:.0%} of it in the env")
    rate = "" if summary["steps_per_second"] is None else f"{summary['steps_per_second']:.0f} steps/s, "
    # whole rollouts: SB3 may train past the steps asked for
    asked = ("" if summary["trained_timesteps"] == summary["requested_timesteps"] else
             f" (asked for {summary['requested_timesteps']}: PPO collects whole rollouts of n_envs × n_steps)")
    print(f"trained {summary['trained_timesteps']} steps{asked} in {summary['seconds']:.0f} s "
          f"({rate}{share}); best policy "
          f"{out / 'best_policy.npz'} (weights only, "
          f"what evaluate-policy loads), resumable model {out / 'best_model.zip'}")
    return 0
