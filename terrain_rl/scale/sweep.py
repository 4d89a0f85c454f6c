"""Training sweeps on Ray Tune: each trial one ``terrain-rl train`` run, an ASHA scheduler on validation success.

A sweep file (YAML) names a training config and the search space over its keys:

.. code-block:: yaml

    base: ppo_rovergrid.yaml           # a `terrain-rl train` config, relative to this file
    timesteps: 200000                  # per trial (default: the base's n_timesteps)
    num_samples: 1                     # draws of the random dimensions, per point of the grid dimensions
    max_concurrent: 2                  # trials at once (default: as many as the cluster's CPUs allow)
    scheduler: {type: asha, grace_evaluations: 2, reduction_factor: 2}   # or {type: fifo}
    search:
      seed: {grid: [0, 1, 2]}          # seeds are a dimension like any other
      learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
      ent_coef: {choice: [0.0, 0.01]}
      env_kwargs.scan_distance: {uniform: [1.0, 2.0]}   # dotted keys reach into env_kwargs

Keys are the training config's (its own keys and PPO's, as ``terrain-rl train`` validates them); a value is
``grid``, ``choice``, ``uniform``, ``loguniform`` or ``randint`` (``[low, high)``) with its list, or a plain value.
Every trial trains with :func:`terrain_rl.rl.train.train` on the config with the trial's values, so a trial is
``terrain-rl train`` on that config, weights for weights; after each validation (every ``eval_freq`` steps) it
reports ``success`` (the validation episodes' success rate) and ``timesteps`` to the scheduler. ASHA stops the
weaker half of the trials at each rung of ``grace_evaluations × eval_freq × reduction_factor^k`` steps.

Output under ``out``: ``trials/<trial id>/`` (each run's files: policies, evaluations, train.json), the results
table ``results.json`` and ``results.md``, and ``best_config.yaml`` (the best trial's training config, ready for
``terrain-rl train``). Ray runs locally (``ray.init`` with this machine's CPUs) or on a cluster by ``address``
(``ray://HOST:10001`` or ``auto``). The ``scale`` extra installs ``ray[tune]``.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

DISTRIBUTIONS = ("grid", "choice", "uniform", "loguniform", "randint")
SWEEP_KEYS = ("base", "timesteps", "num_samples", "max_concurrent", "scheduler", "search", "seed")
SCHEDULERS = ("asha", "fifo")


@dataclass
class Sweep:
    """A validated sweep file."""

    base: dict  #: the base training config, as its YAML mapping (env id → keys)
    search: dict  #: dotted key → ("grid" | "choice" | … , values) or ("value", v)
    timesteps: int
    num_samples: int = 1
    max_concurrent: int | None = None
    scheduler: dict | None = None
    seed: int = 0  #: the search's own seed (random dimensions), not a training seed
    source: str = "sweep"


def _set(mapping: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    for part in parts[:-1]:
        inner = mapping.get(part)
        if inner is None:
            inner = mapping[part] = {}
        if not isinstance(inner, dict):
            raise InputError(f"search key {dotted!r}: {part} is not a mapping in the base config")
        mapping = inner
    mapping[parts[-1]] = value


def trial_config(sweep: Sweep, params: dict):
    """The :class:`~terrain_rl.rl.config.TrainConfig` of a trial: the base with the trial's values."""
    from ..rl.config import config_from_dict

    data = copy.deepcopy(sweep.base)
    (env_id, keys), = data.items()
    keys = dict(keys or {})
    for dotted, value in params.items():
        _set(keys, dotted, value)
    return config_from_dict({env_id: keys}, source=f"{sweep.source} trial {params}")


def load_sweep(path) -> Sweep:
    """Read and validate a sweep file (see the module docstring); every search key is checked against the
    training config's keys by building the config of one draw."""
    path = Path(path)
    from ..rl.config import config_from_dict, read_yaml

    data = read_yaml(path, "sweep file")
    if not isinstance(data, dict):
        raise InputError(f"{path}: a sweep file is a mapping with base, search and the sweep's settings")
    unknown = sorted(set(data) - set(SWEEP_KEYS))
    if unknown:
        raise InputError(f"{path}: unknown sweep key(s) {', '.join(unknown)}; a sweep has {', '.join(SWEEP_KEYS)}")
    if "base" not in data:
        raise InputError(f"{path}: name the training config to sweep over with base: CONFIG.yaml")
    base_path = (path.parent / str(data["base"])).resolve()
    base = read_yaml(base_path)
    config = config_from_dict(base, source=str(base_path))
    search = {}
    for key, spec in (data.get("search") or {}).items():
        if isinstance(spec, dict):
            if len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
                raise InputError(f"{path}: search key {key!r} must be one of {', '.join(DISTRIBUTIONS)} with its "
                                 f"values (e.g. {{grid: [0, 1, 2]}}), got {spec!r}")
            (kind, values), = spec.items()
            if not isinstance(values, list) or not values:
                raise InputError(f"{path}: search key {key!r}: {kind} needs a list of values, got {values!r}")
            if kind in ("uniform", "loguniform", "randint") and (len(values) != 2 or not values[0] < values[1]):
                raise InputError(f"{path}: search key {key!r}: {kind} needs [low, high] with low < high, got "
                                 f"{values!r}")
            if kind == "loguniform" and values[0] <= 0:
                raise InputError(f"{path}: search key {key!r}: loguniform needs low > 0, got {values!r}")
            search[key] = (kind, list(values))
        else:
            search[key] = ("value", spec)
    scheduler = dict(data.get("scheduler") or {"type": "asha"})
    if scheduler.get("type") not in SCHEDULERS:
        raise InputError(f"{path}: scheduler type must be one of {', '.join(SCHEDULERS)}, got {scheduler!r}")
    extra = sorted(set(scheduler) - {"type", "grace_evaluations", "reduction_factor"})
    if extra:
        raise InputError(f"{path}: unknown scheduler key(s) {', '.join(extra)}; asha takes grace_evaluations and "
                         "reduction_factor")
    numbers = {}
    for key, default, low in (("timesteps", config.own["n_timesteps"], 1), ("num_samples", 1, 1),
                              ("max_concurrent", None, 1), ("seed", 0, 0)):
        value = data.get(key, default)
        if value is not None and (not isinstance(value, (int, float)) or int(value) != value or value < low):
            raise InputError(f"{path}: {key} must be a whole number ≥ {low}, got {value!r}")
        numbers[key] = None if value is None else int(value)
    sweep = Sweep(base=base, search=search, scheduler=scheduler, source=str(path), **numbers)
    # every key and value type must make a valid training config: one draw, checked now
    trial_config(sweep, {k: values if kind == "value" else values[0] for k, (kind, values) in search.items()})
    return sweep


def param_space(sweep: Sweep) -> dict:
    """Ray Tune's search space of the sweep."""
    from ray import tune

    space = {}
    for key, (kind, values) in sweep.search.items():
        if kind == "value":
            space[key] = values
        elif kind == "grid":
            space[key] = tune.grid_search(values)
        elif kind == "choice":
            space[key] = tune.choice(values)
        elif kind == "uniform":
            space[key] = tune.uniform(*values)
        elif kind == "loguniform":
            space[key] = tune.loguniform(*values)
        else:
            space[key] = tune.randint(*values)
    return space


def run_trial(params: dict, sweep: Sweep, out: Path) -> None:
    """One trial: ``terrain-rl train`` on the trial's config into ``out/trials/<trial id>``, each validation
    reported to Tune (and nothing returned: Tune would take a return value for one more report)."""
    from ray import tune

    from ..rl.train import train

    config = trial_config(sweep, params)
    trial_dir = Path(out) / "trials" / tune.get_context().get_trial_id()
    train(config, trial_dir, timesteps=sweep.timesteps, progress_bar=False,
          on_evaluation=lambda metrics: tune.report({**metrics, "trial_dir": str(trial_dir)}))


def _scheduler(sweep: Sweep, config):
    if sweep.scheduler["type"] == "fifo":
        return None
    from ray.tune.schedulers import ASHAScheduler

    eval_freq = config.own["eval_freq"]
    return ASHAScheduler(time_attr="timesteps", max_t=max(sweep.timesteps, eval_freq),
                         grace_period=eval_freq * int(sweep.scheduler.get("grace_evaluations", 1)),
                         reduction_factor=float(sweep.scheduler.get("reduction_factor", 2)))


@dataclass
class SweepResult:
    rows: list  #: per trial: params, status, timesteps, success, mean_reward, trial_dir
    best: dict | None
    best_config_path: Path | None
    out: Path


def sweep(path, out, address: str | None = None, *, verbose: int = 0) -> SweepResult:
    """Run a sweep file on Ray Tune (see the module docstring); returns its table and the best trial."""
    try:
        import ray
        from ray import tune
    except ImportError as exc:
        raise InputError("sweeps need Ray Tune: pip install 'terrain-rl[scale]'") from exc
    plan = load_sweep(path)
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    base_config = trial_config(plan, {})
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=verbose > 0,
                     configure_logging=verbose > 0, logging_level="ERROR")
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise InputError(f"cannot start or reach Ray at {address or 'a new local instance'} ({exc}); give "
                             "--address ray://HOST:10001 of a running cluster, or none for a local one") from exc
    try:
        tuner = tune.Tuner(
            tune.with_parameters(run_trial, sweep=plan, out=out),
            param_space=param_space(plan),
            tune_config=tune.TuneConfig(metric="success", mode="max", scheduler=_scheduler(plan, base_config),
                                        num_samples=plan.num_samples, max_concurrent_trials=plan.max_concurrent,
                                        search_alg=_seeded_search(plan)),
            run_config=tune.RunConfig(name="sweep", storage_path=str(out / "ray"), verbose=verbose),
        )
        grid = tuner.fit()
    finally:
        if started_here:
            ray.shutdown()
    from .._atomic import write_text_atomic

    rows = []
    for result in grid:
        metrics = result.metrics or {}
        rows.append({"params": dict(result.config or {}), "status": "error" if result.error else "done",
                     "error": str(result.error)[:300] if result.error else None,
                     "timesteps": metrics.get("timesteps"), "success": metrics.get("success"),
                     "mean_reward": metrics.get("mean_reward"), "trial_dir": metrics.get("trial_dir")})
    rows.sort(key=lambda r: (-(r["success"] if r["success"] is not None and not math.isnan(r["success"]) else -1),
                             -(r["timesteps"] or 0)))
    finished = [r for r in rows if r["status"] == "done" and r["success"] is not None]
    best = finished[0] if finished else None
    best_path = None
    if best is not None:
        best_path = out / "best_config.yaml"
        write_text_atomic(best_path, trial_config(plan, best["params"]).to_yaml())
    write_text_atomic(out / "results.json", json.dumps({"sweep": str(path), "rows": rows}, indent=2, default=str))
    write_text_atomic(out / "results.md", results_table(rows) + "\n")
    return SweepResult(rows, best, best_path, out)


def _seeded_search(plan: Sweep):
    """Ray's default search (grid and random dimensions), seeded so that a sweep draws the same trials."""
    from ray.tune.search.basic_variant import BasicVariantGenerator

    return BasicVariantGenerator(random_state=plan.seed)


def results_table(rows) -> str:
    """The trials as a Markdown table, best first."""
    keys = sorted({k for r in rows for k in r["params"]})
    head = "| " + " | ".join(keys + ["status", "steps", "validation success", "mean reward"]) + " |"
    rule = "|" + "---|" * (len(keys) + 4)
    lines = [head, rule]
    for r in rows:
        values = [_fmt(r["params"].get(k)) for k in keys]
        lines.append("| " + " | ".join(values + [r["status"], _fmt(r["timesteps"]), _fmt(r["success"], pct=True),
                                                  _fmt(r["mean_reward"])]) + " |")
    return "\n".join(lines)


def _fmt(value, pct: bool = False) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        if math.isnan(value):
            return "–"
        return f"{100 * value:.0f} %" if pct else f"{value:.4g}"
    return str(value)
