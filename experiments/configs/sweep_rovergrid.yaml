# A Ray Tune sweep over the shipped PPO config: `terrain-rl sweep --config experiments/configs/sweep_rovergrid.yaml`
# (pip install 'terrain-rl[scale]'; add --address ray://HOST:10001 for a cluster). Every trial is
# `terrain-rl train` on ppo_rovergrid.yaml with the trial's values; ASHA stops the weaker half at each rung of
# 2 × eval_freq (100k steps) × 2^k. Three training seeds per point, as the RL issue asks for spread.
base: ppo_rovergrid.yaml
timesteps: 600000
num_samples: 4
seed: 0
scheduler: {type: asha, grace_evaluations: 2, reduction_factor: 2}
search:
  seed: {grid: [0, 1, 2]}
  learning_rate: {choice: [lin_3e-4, lin_5e-4, lin_1e-3]}
  ent_coef: {loguniform: [0.001, 0.03]}
  env_kwargs.scan_distance: {choice: [1.0, 1.5, 2.0]}
