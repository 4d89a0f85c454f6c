"""Convert an SB3 PPO ``.zip`` you trust into the weights-only policy file that evaluation loads.

    python experiments/export_policy_weights.py experiments/policies/ppo_rovergrid.zip \
        --config experiments/policies/ppo_rovergrid.yaml -o experiments/policies/ppo_rovergrid.npz

Loading the ``.zip`` unpickles it (it can run code), so run this only on models you trained yourself; the
``.npz`` it writes holds plain arrays and the config's YAML, and loads without pickle. This is how the shipped
policy was converted; ``terrain-rl train`` now writes ``best_policy.npz`` itself.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="an SB3 PPO .zip (unpickled: only one you trust)")
    parser.add_argument("--config", required=True, help="the YAML config it was trained with")
    parser.add_argument("-o", "--output", required=True, help="policy weights .npz to write")
    args = parser.parse_args(argv)

    import numpy as np

    from terrain_rl.rl.config import load_config
    from terrain_rl.rl.policy import load_agent, load_model, save_policy

    config = load_config(args.config)
    model = load_model(args.model, trust_pickle=True)
    save_policy(model, args.output, config)
    # The rebuilt policy must act exactly as the model did.
    policy = load_agent(args.output, model.observation_space, model.action_space)
    observation = model.observation_space.sample()
    same = np.array_equal(model.predict(observation, deterministic=True)[0],
                          policy.predict(observation, deterministic=True)[0])
    print(f"wrote {args.output}: {sum(p.numel() for p in model.policy.parameters())} parameters; same action on a "
          f"sampled observation: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
