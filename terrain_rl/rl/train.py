"""PPO training of rover policies on ``TerrainRL/RoverGrid-v0`` or ``-v1`` (stable-baselines3), read top to bottom.

:func:`train` does, in order: build the training env (the native batched env behind
:class:`~terrain_rl.envs.sb3.SB3VecEnvAdapter`, ``vec_env: native``, or ``SubprocVecEnv`` of single envs,
``vec_env: subproc``, each inside ``VecMonitor`` and ``VecCheckNan``) and the validation env; build the PPO
model (or load the one to resume); add an ``EvalCallback`` on the validation seeds (best model) and a
``CheckpointCallback``; learn, with TensorBoard logs and SB3's progress bar; save the models and a summary.
The config is :class:`~terrain_rl.rl.config.TrainConfig`; the network is :mod:`terrain_rl.rl.policy`.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path

from .._atomic import write_text_atomic
from ..errors import InputError
from .config import TrainConfig


def make_vec_env(config: TrainConfig, n_envs: int, seeds: str, seed: int, workers: int = 1):
    """The SB3 vectorised env of a config on a seed set, with VecMonitor and VecCheckNan; the native batched
    env's rovers over ``workers`` processes."""
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecCheckNan, VecMonitor

    env_kwargs = {**config.env_kwargs(), "terrain_seeds": seeds}
    if config.own["vec_env"] == "subproc" and n_envs > 1:
        venv = SubprocVecEnv([_single_env_factory(config.env_id, env_kwargs) for _ in range(n_envs)])
    else:
        from ..envs import make_vector_env
        from ..envs.sb3 import SB3VecEnvAdapter

        venv = SB3VecEnvAdapter(make_vector_env(config.env_id, n_envs, workers=workers, **env_kwargs))
    venv.seed(seed)
    return VecCheckNan(VecMonitor(venv), raise_exception=True)


def _single_env_factory(env_id: str, env_kwargs: dict):
    def make():
        from terrain_rl.envs import make_env

        return make_env(env_id, **env_kwargs)

    return make


def train(config: TrainConfig, out, timesteps: int | None = None, resume=None, progress_bar: bool = True,
          verbose: int = 0, *, trust_pickle: bool = False, on_evaluation=None, init_weights=None) -> dict:
    """Train PPO as ``config`` says. Returns a summary.

    Writes ``out/best_policy.npz`` and ``out/final_policy.npz`` (weights only, safe to load: what evaluation
    takes), ``out/best_model.zip`` and ``out/final_model.zip`` (SB3's, with the optimiser, to resume from),
    checkpoints, ``out/evaluations.npz``, TensorBoard logs under ``out/tb``, ``out/config.yaml`` and
    ``out/train.json``. Resuming from an SB3 ``.zip`` unpickles it, so it needs ``trust_pickle=True``.
    ``on_evaluation`` is called after every validation with ``{"timesteps", "success", "mean_reward"}`` (a
    sweep reports it to its scheduler). ``init_weights``: a weights-only policy (``.npz``) whose network the new
    model starts from, e.g. a grid-trained policy fine-tuned in the MuJoCo env; its spaces and network must be
    this config's."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback

    from .policy import load_model, save_policy

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    own = config.own
    torch.set_num_threads(own["torch_threads"])
    timesteps = int(own["n_timesteps"] if timesteps is None else timesteps)
    if timesteps < 1:
        raise InputError(f"timesteps must be ≥ 1, got {timesteps}")
    if resume is not None and init_weights is not None:
        raise InputError("give --resume (a checkpoint to continue) or --init-weights (a policy to start from), "
                         "not both")

    # 1. the envs: training terrains, and validation terrains for the best model
    n_envs = own["n_envs"]
    env = make_vec_env(config, n_envs, "train", own["seed"], workers=own["env_workers"])
    eval_env = make_vec_env(config, own["eval_envs"], "validation", own["seed"] + 1)
    (out / "config.yaml").write_text(config.to_yaml())

    # 2. the model: a new PPO, or the checkpoint to resume under this config's settings
    if resume is not None:
        model = load_model(resume, env, hyperparameters=config.ppo_kwargs(), trust_pickle=trust_pickle)
        model.tensorboard_log = str(out / "tb")
        reset = False
    else:
        try:
            model = PPO(own["policy"], env, policy_kwargs=config.policy_kwargs(), tensorboard_log=str(out / "tb"),
                        seed=own["seed"], device="cpu", verbose=verbose, **config.ppo_kwargs())
        except TypeError as exc:
            raise InputError(f"{config.source}: stable-baselines3 rejected the config ({exc})") from None
        reset = True
        if init_weights is not None:
            start_from_weights(model, init_weights)

    # 3. the callbacks: evaluation (best model, evaluations.npz) and checkpoints, every so many env steps
    eval_cb = EvalCallback(eval_env, n_eval_episodes=own["eval_episodes"],
                           eval_freq=max(own["eval_freq"] // n_envs, 1), best_model_save_path=str(out),
                           log_path=str(out), deterministic=True, verbose=verbose,
                           callback_on_new_best=_save_policy_on_best(out / "best_policy.npz", config),
                           callback_after_eval=None if on_evaluation is None else _report_evaluation(on_evaluation))
    ckpt_cb = CheckpointCallback(save_freq=max(own["checkpoint_freq"] // n_envs, 1),
                                 save_path=str(out / "checkpoints"), name_prefix="ppo")
    if progress_bar and not _progress_bar_available():
        warnings.warn("SB3's progress bar needs tqdm and rich; training without it", stacklevel=2)
        progress_bar = False

    # 4. learn
    began, steps_before = time.perf_counter(), int(model.num_timesteps) if not reset else 0
    model.learn(total_timesteps=timesteps, callback=CallbackList([eval_cb, ckpt_cb]), progress_bar=progress_bar,
                reset_num_timesteps=reset, tb_log_name="ppo")
    seconds = time.perf_counter() - began

    # 5. save: the final model, a best model even if no evaluation ran, and the summary
    model.save(out / "final_model.zip")
    save_policy(model, out / "final_policy.npz", config)
    if not (out / "best_model.zip").exists():
        model.save(out / "best_model.zip")
        save_policy(model, out / "best_policy.npz", config)
    env_seconds = _env_seconds(env) + _env_seconds(eval_env)
    # SB3 collects whole rollouts (n_envs × n_steps), so it may train past the steps asked for; a resumed model
    # counts its checkpoint's steps too: the rate is of the steps this call trained
    trained = int(model.num_timesteps) - steps_before
    summary = {"timesteps": int(model.num_timesteps), "trained_timesteps": trained, "requested_timesteps": timesteps,
               "seconds": seconds, "steps_per_second": _finite(trained / seconds if seconds > 0 else math.nan),
               # None where unknown (SubprocVecEnv does not time its envs; no evaluation ran: SB3's -inf), for
               # strict JSON readers refuse NaN and Infinity
               "env_seconds": _finite(env_seconds),
               "env_share": _finite(env_seconds / seconds if seconds > 0 else math.nan),
               "best_mean_reward": _finite(float(eval_cb.best_mean_reward)),
               "resumed_from": str(resume) if resume else None}
    write_text_atomic(out / "train.json", json.dumps(summary, indent=2, allow_nan=False))
    env.close()
    eval_env.close()
    return summary


def start_from_weights(model, path) -> None:
    """Load a weights-only policy's network into ``model``'s (the value head included): same spaces, same net."""
    from .policy import load_policy

    source = load_policy(path, model.observation_space, model.action_space)
    try:
        model.policy.load_state_dict(source.state_dict())
    except RuntimeError as exc:
        raise InputError(f"{path}: its network is not this config's ({str(exc).splitlines()[0]}); use the "
                         "policy_kwargs it was trained with") from None


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _env_seconds(venv) -> float:
    """Seconds the native batched env spent in resets and steps (NaN for ``SubprocVecEnv``, which does not say)."""
    while not hasattr(venv, "env_seconds"):
        venv = getattr(venv, "venv", None)
        if venv is None:
            return math.nan
    return float(venv.env_seconds)


def _save_policy_on_best(path, config):
    """An SB3 callback for EvalCallback's ``callback_on_new_best``: the weights-only policy beside best_model.zip."""
    from stable_baselines3.common.callbacks import BaseCallback

    from .policy import save_policy

    class SavePolicyOnBest(BaseCallback):
        def _on_step(self) -> bool:
            save_policy(self.model, path, config)
            return True

    return SavePolicyOnBest()


def _report_evaluation(report):
    """An SB3 callback for EvalCallback's ``callback_after_eval``: the validation's success rate and reward."""
    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback

    class ReportEvaluation(BaseCallback):
        def _on_step(self) -> bool:
            evaluation = self.parent
            successes = evaluation.evaluations_successes[-1] if evaluation.evaluations_successes else []
            report({"timesteps": int(self.num_timesteps),
                    "success": float(np.mean(successes)) if len(successes) else math.nan,
                    "mean_reward": float(evaluation.last_mean_reward)})
            return True

    return ReportEvaluation()


def _progress_bar_available() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True
