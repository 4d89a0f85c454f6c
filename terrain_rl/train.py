"""stable-baselines3 training and evaluation of rover policies on ``TerrainRL/RoverGrid-v0``.

Configs are YAML in the style of RL Baselines3 Zoo: one top-level key, the env id, holding ``n_envs``,
``n_timesteps``, ``policy`` (``MultiInputPolicy``), ``policy_kwargs`` (a ``dict(...)`` string as in the Zoo, or a
mapping), ``env_kwargs``, every PPO argument by its SB3 name, and this module's own keys (:data:`OWN_KEYS`).
A key that is neither raises :class:`~terrain_rl.errors.InputError` naming it and the valid ones.

Training: the native batched env behind :class:`~terrain_rl.envs.sb3.SB3VecEnvAdapter` (``vec_env: native``)
or ``SubprocVecEnv`` of single envs (``vec_env: subproc``), ``VecMonitor`` and ``VecCheckNan``; an
``EvalCallback`` on the validation seeds (best model), a ``CheckpointCallback``, TensorBoard logs and SB3's
progress bar. ``policy_kwargs`` are rebuilt for every model, because SB3 mutates the dict it is given.
"""

from __future__ import annotations

import ast
import copy
import inspect
import json
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import FileFormatError, InputError

ENV_ID = "TerrainRL/RoverGrid-v0"

#: Keys of a config that are not PPO arguments.
OWN_KEYS = ("n_envs", "n_timesteps", "policy", "policy_kwargs", "env_kwargs", "vec_env", "eval_freq",
            "eval_episodes", "eval_envs", "checkpoint_freq", "torch_threads", "seed")
VEC_ENVS = ("native", "subproc")
#: PPO arguments the config may not set (the trainer owns them).
RESERVED = ("self", "policy", "env", "tensorboard_log", "policy_kwargs", "verbose", "seed", "device",
            "_init_setup_model")


#: PPO arguments that may be a Zoo-style linear schedule ``lin_<initial value>``.
SCHEDULED = ("learning_rate", "clip_range")


def _schedule(value):
    if isinstance(value, str):
        if not value.startswith("lin_"):
            raise InputError(f"a schedule is written lin_<initial value> (e.g. lin_3e-4), got {value!r}")
        try:
            initial = float(value[4:])
        except ValueError:
            raise InputError(f"a schedule is written lin_<initial value> (e.g. lin_3e-4), got {value!r}") from None
        return _Linear(initial)
    return value


class _Linear:
    """``initial × progress_remaining`` (1 → 0 over training), as the Zoo's ``lin_`` schedules."""

    def __init__(self, initial: float):
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


def ppo_keys() -> tuple[str, ...]:
    from stable_baselines3 import PPO

    return tuple(k for k in inspect.signature(PPO.__init__).parameters if k not in RESERVED)


# ---------------------------------------------------------------------------------------------------------
# The features extractor


def small_cnn_class():
    """:class:`terrain_rl.policy.SmallCNN`, imported on first use so that importing this module needs no torch."""
    from .policy import SmallCNN

    return SmallCNN


# ---------------------------------------------------------------------------------------------------------
# Configs

_ACTIVATIONS = {"nn.ReLU": "ReLU", "nn.Tanh": "Tanh", "nn.ELU": "ELU", "nn.LeakyReLU": "LeakyReLU"}


def _literal(node):
    """A restricted evaluation of a Zoo ``policy_kwargs`` string: literals, dict(...) and nn activations."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e) for e in node.elts]
    if isinstance(node, ast.Dict):
        return {_literal(k): _literal(v) for k, v in zip(node.keys, node.values, strict=True)}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args:
        return {kw.arg: _literal(kw.value) for kw in node.keywords}
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        name = f"{node.value.id}.{node.attr}"
        if name in _ACTIVATIONS:
            return ("activation", _ACTIVATIONS[name])
    raise InputError(f"policy_kwargs may hold only numbers, strings, lists, dict(...) and {sorted(_ACTIVATIONS)}; "
                     f"cannot read {ast.unparse(node)!r}")


def parse_policy_kwargs(value) -> dict:
    if value is None:
        return {}
    if isinstance(value, str):
        try:
            tree = ast.parse(value, mode="eval")
        except SyntaxError as exc:
            raise InputError(f"policy_kwargs is not a valid dict(...) expression: {exc.msg}") from None
        value = _literal(tree.body)
    if not isinstance(value, dict):
        raise InputError(f"policy_kwargs must be a mapping or a dict(...) string, got {type(value).__name__}")
    return value


def _materialise(value):
    from torch import nn

    if isinstance(value, tuple) and len(value) == 2 and value[0] == "activation":
        return getattr(nn, value[1])
    if isinstance(value, dict):
        return {k: _materialise(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_materialise(v) for v in value]
    return value


@dataclass
class TrainConfig:
    """A validated config: the env id, the trainer's own keys, PPO's keyword arguments."""

    env_id: str
    own: dict
    ppo: dict
    source: str = ""

    def policy_kwargs(self) -> dict:
        """A fresh ``policy_kwargs`` dict (SB3 mutates the one it is given), with the small CNN."""
        kwargs = _materialise(copy.deepcopy(parse_policy_kwargs(self.own.get("policy_kwargs"))))
        kwargs.setdefault("features_extractor_class", small_cnn_class())
        return kwargs

    def env_kwargs(self) -> dict:
        return copy.deepcopy(dict(self.own.get("env_kwargs") or {}))

    def ppo_kwargs(self) -> dict:
        """PPO's keyword arguments, with the Zoo's ``lin_<value>`` schedules as functions of progress."""
        return {k: _schedule(v) if k in SCHEDULED else v for k, v in self.ppo.items()}

    def to_dict(self) -> dict:
        return {self.env_id: {**self.own, **self.ppo}}


def load_config(path) -> TrainConfig:
    """Read and validate a Zoo-style YAML config (see the module docstring)."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: no such config file") from None
    except yaml.YAMLError as exc:
        raise FileFormatError(f"{path}: not valid YAML ({exc})") from None
    return config_from_dict(data, source=str(path))


def config_from_dict(data, source: str = "config") -> TrainConfig:
    if not isinstance(data, dict) or len(data) != 1:
        raise InputError(f"{source}: a config has one top-level key, the env id (e.g. {ENV_ID}:), holding the "
                         "hyperparameters")
    (env_id, params), = data.items()
    from gymnasium.envs.registration import registry

    import terrain_rl.envs  # noqa: F401  (registers the ids)

    if env_id not in registry:
        known = sorted(k for k in registry if k.startswith("TerrainRL/"))
        raise InputError(f"{source}: unknown env id {env_id!r}; terrain_rl registers {', '.join(known)}")
    if env_id != ENV_ID:
        raise InputError(f"{source}: training is supported on {ENV_ID} (the MuJoCo env is for evaluation and "
                         f"transfer), got {env_id!r}")
    params = dict(params or {})
    valid = set(OWN_KEYS) | set(ppo_keys())
    unknown = sorted(set(params) - valid)
    if unknown:
        raise InputError(f"{source}: unknown config key(s) {', '.join(unknown)}; stable-baselines3 PPO and the "
                         f"trainer accept {', '.join(sorted(valid))}")
    own = {k: params.pop(k) for k in list(params) if k in OWN_KEYS}
    own.setdefault("n_envs", 16)
    own.setdefault("n_timesteps", 100_000)
    own.setdefault("policy", "MultiInputPolicy")
    own.setdefault("vec_env", "native")
    own.setdefault("eval_freq", 20_000)
    own.setdefault("eval_episodes", 50)
    own.setdefault("eval_envs", 10)
    own.setdefault("checkpoint_freq", 50_000)
    own.setdefault("torch_threads", 1)
    own.setdefault("seed", 0)
    if own["policy"] != "MultiInputPolicy":
        raise InputError(f"{source}: policy must be MultiInputPolicy (the observation is a Dict), got "
                         f"{own['policy']!r}")
    if own["vec_env"] not in VEC_ENVS:
        raise InputError(f"{source}: vec_env must be one of {VEC_ENVS}, got {own['vec_env']!r}")
    for key in ("n_envs", "n_timesteps", "eval_freq", "eval_episodes", "eval_envs", "checkpoint_freq",
                "torch_threads"):
        value = own[key]
        if not isinstance(value, (int, float)) or int(value) != value or value < 1:
            raise InputError(f"{source}: {key} must be a whole number ≥ 1, got {value!r}")
        own[key] = int(value)
    if not isinstance(own.get("env_kwargs") or {}, dict):
        raise InputError(f"{source}: env_kwargs must be a mapping of env arguments")
    parse_policy_kwargs(own.get("policy_kwargs"))
    for key in SCHEDULED:
        if key in params:
            _schedule(params[key])
    return TrainConfig(env_id=env_id, own=own, ppo=params, source=source)


# ---------------------------------------------------------------------------------------------------------
# Environments


def make_vec_env(config: TrainConfig, n_envs: int, seeds: str, seed: int):
    """The SB3 vectorised env of a config on a seed set, with VecMonitor and VecCheckNan."""
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecCheckNan, VecMonitor

    env_kwargs = {**config.env_kwargs(), "terrain_seeds": seeds}
    if config.own["vec_env"] == "subproc" and n_envs > 1:
        venv = SubprocVecEnv([_single_env_factory(config.env_id, env_kwargs) for _ in range(n_envs)])
    else:
        from .envs.sb3 import SB3VecEnvAdapter

        venv = SB3VecEnvAdapter(num_envs=n_envs, **env_kwargs)
    venv.seed(seed)
    return VecCheckNan(VecMonitor(venv), raise_exception=True)


def _single_env_factory(env_id: str, env_kwargs: dict):
    def make():
        import gymnasium as gym

        import terrain_rl.envs  # noqa: F401

        return gym.make(env_id, **env_kwargs)

    return make


def check_compatible(model, observation_space, action_space, what: str) -> None:
    """Raise :class:`InputError` if a loaded model's spaces are not the env's."""
    if model.observation_space != observation_space:
        raise InputError(f"{what} was trained on a different observation space ({model.observation_space}); this "
                         f"env has {observation_space}. Use the env_kwargs it was trained with (crop_size …)")
    if model.action_space != action_space:
        raise InputError(f"{what} was trained on a different action space ({model.action_space}); this env has "
                         f"{action_space}. Use the same action_type")


def load_model(path, env=None, hyperparameters: dict | None = None):
    """Load a PPO model; with ``env`` check its spaces and attach it; ``hyperparameters`` (PPO arguments)
    replace the saved ones (a resumed run trains under its config's settings)."""
    from stable_baselines3 import PPO

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such model file (a .zip saved by stable-baselines3)")
    try:
        model = PPO.load(path, device="cpu", custom_objects=dict(hyperparameters or {}) or None)
    except (ValueError, KeyError, OSError, EOFError) as exc:
        raise FileFormatError(f"{path}: not a readable stable-baselines3 PPO model ({exc})") from None
    if env is not None:
        check_compatible(model, env.observation_space, env.action_space, str(path))
        model.set_env(env)
    return model


# ---------------------------------------------------------------------------------------------------------
# Training


def train(config: TrainConfig, out, timesteps: int | None = None, resume=None, progress_bar: bool = True,
          verbose: int = 0) -> dict:
    """Train PPO as ``config`` says; writes ``out/best_model.zip``, ``out/final_model.zip``, checkpoints,
    ``out/evaluations.npz``, TensorBoard logs under ``out/tb`` and ``out/train.json``. Returns a summary."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    own = config.own
    torch.set_num_threads(own["torch_threads"])
    timesteps = int(own["n_timesteps"] if timesteps is None else timesteps)
    if timesteps < 1:
        raise InputError(f"timesteps must be ≥ 1, got {timesteps}")
    n_envs = own["n_envs"]
    env = make_vec_env(config, n_envs, "train", own["seed"])
    eval_env = make_vec_env(config, own["eval_envs"], "validation", own["seed"] + 1)
    (out / "config.yaml").write_text(_dump_yaml(config.to_dict()))
    if resume is not None:
        model = load_model(resume, env, hyperparameters=config.ppo_kwargs())
        model.tensorboard_log = str(out / "tb")
        reset = False
    else:
        try:
            model = PPO(own["policy"], env, policy_kwargs=config.policy_kwargs(), tensorboard_log=str(out / "tb"),
                        seed=own["seed"], device="cpu", verbose=verbose, **config.ppo_kwargs())
        except TypeError as exc:
            raise InputError(f"{config.source}: stable-baselines3 rejected the config ({exc})") from None
        reset = True
    eval_cb = EvalCallback(eval_env, n_eval_episodes=own["eval_episodes"],
                           eval_freq=max(own["eval_freq"] // n_envs, 1), best_model_save_path=str(out),
                           log_path=str(out), deterministic=True, verbose=verbose)
    ckpt_cb = CheckpointCallback(save_freq=max(own["checkpoint_freq"] // n_envs, 1),
                                 save_path=str(out / "checkpoints"), name_prefix="ppo")
    if progress_bar and not _progress_bar_available():
        warnings.warn("SB3's progress bar needs tqdm and rich; training without it", stacklevel=2)
        progress_bar = False
    began = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=CallbackList([eval_cb, ckpt_cb]), progress_bar=progress_bar,
                reset_num_timesteps=reset, tb_log_name="ppo")
    seconds = time.perf_counter() - began
    model.save(out / "final_model.zip")
    if not (out / "best_model.zip").exists():
        model.save(out / "best_model.zip")
    summary = {"timesteps": int(model.num_timesteps), "seconds": seconds,
               "steps_per_second": timesteps / seconds if seconds > 0 else math.inf,
               "best_mean_reward": float(eval_cb.best_mean_reward), "resumed_from": str(resume) if resume else None}
    (out / "train.json").write_text(json.dumps(summary, indent=2))
    env.close()
    eval_env.close()
    return summary


def _progress_bar_available() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def _dump_yaml(data) -> str:
    import yaml

    return yaml.safe_dump(data, sort_keys=False)


# ---------------------------------------------------------------------------------------------------------
# Evaluation

AGENTS = ("policy", "planner (sensed)", "planner (oracle)")
#: Also available: "policy (stochastic)", the policy sampling its actions instead of taking the most likely.


def env_kwargs_for_model(model_path, config_path=None) -> dict:
    """The env_kwargs a model was trained with: from ``config_path``, else ``MODEL.yaml`` or the run's
    ``config.yaml`` beside the model."""
    model_path = Path(model_path)
    candidates = [Path(config_path)] if config_path else [model_path.with_suffix(".yaml"),
                                                          model_path.parent / "config.yaml"]
    for path in candidates:
        if path.is_file():
            return load_config(path).env_kwargs()
    if config_path:
        raise InputError(f"{config_path}: no such config file")
    return {}


def evaluate(model_path, episodes: int = 100, seeds="heldout", env_kwargs: dict | None = None,
             agents=AGENTS, record: int = 6) -> dict:
    """Run ``episodes`` episodes (terrain ``seeds[k % len]``, start and goal from ``reset(seed=k)``) for each
    agent on the same episodes. Returns ``{"rows": {agent: metrics}, "trajectories": [...], ...}``."""
    import gymnasium as gym
    import torch

    from .envs import world as world_mod
    from .envs.baselines import PlannerAgent

    seed_list = world_mod.resolve_seeds(seeds)
    overlap = sorted(set(seed_list) & set(world_mod.TRAIN_SEEDS))
    if overlap:
        warnings.warn(f"evaluating on {len(overlap)} terrain seed(s) that are in the training set (e.g. "
                      f"{overlap[:3]}); the figures will not measure generalisation", stacklevel=2)
    if int(episodes) != episodes or episodes < 1:
        raise InputError(f"episodes must be a whole number ≥ 1, got {episodes!r}")
    env_kwargs = {**(env_kwargs or {}), "terrain_seeds": list(seed_list)}
    env = gym.make(ENV_ID, **env_kwargs).unwrapped
    torch.set_num_threads(1)  # one observation at a time: threads only add overhead
    model = None
    if any(a.startswith("policy") for a in agents):
        model = load_model(model_path)
        check_compatible(model, env.observation_space, env.action_space, str(model_path))
    rows, trajectories = {}, []
    for agent in agents:
        results = []
        learned = agent.startswith("policy")
        planner = None if learned else PlannerAgent(env, "sensed" if "sensed" in agent else "oracle")
        deterministic = agent != "policy (stochastic)"
        decide = 0.0
        for k in range(int(episodes)):
            obs, info = env.reset(seed=k, options={"terrain_seed": seed_list[k % len(seed_list)]})
            if planner is not None:
                planner.reset()
            done = False
            while not done:
                t0 = time.perf_counter()
                if planner is None:
                    action, _ = model.predict(obs, deterministic=deterministic)
                else:
                    action = planner.act(obs)
                decide += time.perf_counter() - t0
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            results.append({"status": info["status"], "cost": info["path_cost"], "length": info["path_length"],
                            "steps": info["steps"], "terrain_seed": info["terrain_seed"]})
            if k < record:
                trajectories.append({"agent": agent, "episode": k, "terrain_seed": info["terrain_seed"],
                                     "path": np.asarray(env.path).tolist(), "goal": list(env.goal),
                                     "status": info["status"]})
        rows[agent] = {"results": results, "decide_seconds": decide}
    return {"rows": rows, "trajectories": trajectories, "episodes": int(episodes), "seeds": list(seed_list),
            "dt": env.cfg.dt, "env_kwargs": {k: v for k, v in env_kwargs.items() if k != "terrain_seeds"}}


def summarise(evaluation: dict) -> dict:
    """Per agent: success and crash rates, mean path length and cost (successful episodes), the cost ratio to
    the oracle on the episodes both reached, mean episode time and decision time per step."""
    rows = evaluation["rows"]
    oracle = rows.get("planner (oracle)")
    table = {}
    for agent, row in rows.items():
        res = row["results"]
        n = len(res)
        ok = [r for r in res if r["status"] == "goal"]
        crash = [r for r in res if r["status"] in ("crash", "off_map")]
        steps = sum(r["steps"] for r in res)
        entry = {
            "success_rate": len(ok) / n, "crash_rate": len(crash) / n,
            "timeout_rate": sum(r["status"] == "timeout" for r in res) / n,
            "mean_length": float(np.mean([r["length"] for r in ok])) if ok else math.nan,
            "mean_cost": float(np.mean([r["cost"] for r in ok])) if ok else math.nan,
            "mean_time_s": float(np.mean([r["steps"] for r in ok]) * evaluation["dt"]) if ok else math.nan,
            "decide_ms_per_step": 1000.0 * row["decide_seconds"] / max(steps, 1),
        }
        if oracle is not None:
            both = [(a["cost"], b["cost"]) for a, b in zip(res, oracle["results"], strict=True)
                    if a["status"] == "goal" and b["status"] == "goal"]
            entry["cost_vs_oracle"] = float(np.mean([a for a, _ in both]) / np.mean([b for _, b in both])) \
                if both else math.nan
        table[agent] = entry
    return table


def markdown_table(table: dict, episodes: int) -> str:
    lines = [f"| agent ({episodes} held-out episodes) | success | crash | timeout | mean path length (m) | "
             "mean path cost | cost / oracle | mean time (s) | decision (ms/step) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for agent, e in table.items():
        lines.append(f"| {agent} | {e['success_rate']:.0%} | {e['crash_rate']:.0%} | {e['timeout_rate']:.0%} | "
                     f"{e['mean_length']:.2f} | {e['mean_cost']:.2f} | {e.get('cost_vs_oracle', math.nan):.2f} | "
                     f"{e['mean_time_s']:.1f} | {e['decide_ms_per_step']:.2f} |")
    return "\n".join(lines) + "\n"


def trajectory_figure(evaluation: dict, path, env_kwargs: dict | None = None) -> None:
    """Ground-truth maps of the recorded episodes with each agent's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .envs.base import RoverConfig
    from .envs.world import get_world

    cfg = RoverConfig.from_kwargs(ENV_ID, {**(env_kwargs or evaluation.get("env_kwargs") or {})})
    episodes = sorted({t["episode"] for t in evaluation["trajectories"]})
    cols = min(3, len(episodes))
    rows = int(math.ceil(len(episodes) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    colors = {"policy": "tab:blue", "policy (stochastic)": "tab:purple", "planner (sensed)": "tab:orange",
              "planner (oracle)": "tab:green"}
    for ax, ep in zip(axes.ravel(), episodes, strict=False):
        tr = [t for t in evaluation["trajectories"] if t["episode"] == ep]
        world = get_world(tr[0]["terrain_seed"], **cfg.world_kwargs())
        shade = np.where(world.blocked, 0.55, 1.0 - 0.5 * world.cost)
        shade[world.truth_map.passable == 0] = 0.15
        ax.imshow(shade, origin="lower", extent=world.fine.extent, cmap="gray", vmin=0, vmax=1)
        for t in tr:
            p = np.asarray(t["path"])
            ax.plot(p[:, 0], p[:, 1], color=colors.get(t["agent"], "k"), lw=1.6,
                    label=f"{t['agent']}: {t['status']}")
        ax.plot(*p[0], "o", color="gold", ms=7)
        ax.plot(*tr[0]["goal"], "*", color="tab:red", ms=12)
        ax.set_title(f"terrain {tr[0]['terrain_seed']}, episode {ep}", fontsize=9)
        ax.legend(fontsize=6, loc="lower left")
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes.ravel()[len(episodes):]:
        ax.axis("off")
    fig.suptitle("held-out terrains: hazards black, crash zone grey; start ● goal ★", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def learning_curve_figure(run_dir, path) -> None:
    """Validation success rate and mean reward against timesteps from ``run_dir/evaluations.npz``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    file = Path(run_dir) / "evaluations.npz"
    if not file.is_file():
        raise InputError(f"{file}: no evaluations (the EvalCallback writes it during training)")
    with np.load(file) as data:
        steps = data["timesteps"]
        reward = data["results"].mean(axis=1)
        success = data["successes"].mean(axis=1) if "successes" in data.files and data["successes"].size else None
    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.plot(steps, reward, color="tab:blue", label="mean return")
    ax.set_xlabel("timesteps")
    ax.set_ylabel("mean return (validation)")
    if success is not None:
        ax2 = ax.twinx()
        ax2.plot(steps, success, color="tab:green", label="success rate")
        ax2.set_ylabel("success rate (validation)")
        ax2.set_ylim(0, 1)
    ax.set_title("PPO on TerrainRL/RoverGrid-v0 (validation terrains)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
