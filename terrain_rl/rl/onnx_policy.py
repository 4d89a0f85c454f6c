"""A trained policy as ONNX, and :class:`OnnxPolicy`, which runs it with onnxruntime and no torch.

:func:`export_onnx` (needs torch; ``terrain-rl export-policy POLICY.npz -o policy.onnx``) traces the deterministic
actor of a policy weights file: the observation's ``map`` (uint8), ``goal``, ``speed`` (and ``route``, for a
policy trained with the envs' route hint) in, SB3's own
preprocessing (the map scaled to [0, 1]), the features extractor, the actor's MLP and action head, and out
``action`` (the arg-max arc for the ``arcs`` actions, the mean clipped to the action box for continuous ones)
and ``scores`` (the logits or the mean before clipping). The training config and both spaces go into the
model's metadata, so the file alone says what env it fits.

:class:`OnnxPolicy` imports only numpy and onnxruntime (``pip install 'terrain-rl[deploy]'``): what a rover's
computer needs to act. An ONNX file is a protobuf of tensors and operators, so loading it cannot run code; a file
that is not ONNX, or not one of these policies, is refused with a clear error. ``predict`` has SB3's signature,
so ``evaluate-policy`` and the envs take either.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, InputError
from .spaces import describe_space

#: The metadata key holding the policy's header (config YAML, spaces) in an exported model.
METADATA_KEY = "terrain_rl.policy"
INPUTS = ("map", "goal", "speed")
#: Every observation key of the rover envs, in the order a model takes them: ``route`` only with guidance.
ROVER_INPUTS = (*INPUTS, "route")
OPSET = 17


def export_onnx(policy_path, out, *, opset: int = OPSET) -> Path:
    """Export the deterministic actor of a policy weights ``.npz`` to ``out`` (``.onnx``), atomically."""
    import warnings

    import onnx
    import torch

    from .._atomic import atomic_path
    from .policy import DeterministicActor, load_policy, read_policy_header

    out = Path(out)
    if out.suffix.lower() != ".onnx":
        raise InputError(f"{out}: an ONNX policy is written as .onnx; name it …/{out.stem or 'policy'}.onnx")
    policy = load_policy(policy_path)
    header = read_policy_header(policy_path)
    actor = DeterministicActor(policy).eval()
    space = policy.observation_space
    inputs = [k for k in ROVER_INPUTS if k in space.spaces]
    if not set(INPUTS) <= set(space.spaces) <= set(ROVER_INPUTS):
        raise InputError(f"{policy_path}: the policy's observation has {sorted(space.spaces)}; the ONNX export "
                         f"takes the rover envs' {', '.join(INPUTS)} (and route, with guidance)")
    example = tuple(torch.zeros((1,) + space[k].shape, dtype=torch.uint8 if k == "map" else torch.float32)
                    for k in inputs)
    batch = {name: {0: "batch"} for name in (*inputs, "action", "scores")}
    with atomic_path(out) as temporary, warnings.catch_warnings():
        # the TorchScript exporter: the torch.export one needs onnxscript, one more dependency for the same graph
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(actor, example, str(temporary), input_names=inputs, output_names=["action", "scores"],
                          dynamic_axes=batch, opset_version=opset, dynamo=False)
        model = onnx.load(str(temporary))
        entry = model.metadata_props.add()
        entry.key = METADATA_KEY
        entry.value = json.dumps({"config": header["config"], "observation_space": header["observation_space"],
                                  "action_space": header["action_space"], "source": str(policy_path),
                                  "num_timesteps": header.get("num_timesteps")})
        onnx.checker.check_model(model)
        onnx.save(model, str(temporary))
    return out


class OnnxPolicy:
    """An exported policy run by onnxruntime: ``predict(observation, deterministic=True)`` as SB3's.

    Args:
        path: the ``.onnx`` file :func:`export_onnx` wrote.
        observation_space, action_space: the env's; refused if the policy was trained on others.
        threads: onnxruntime's intra-op threads (1: one decision at a time on one core).
    """

    def __init__(self, path, observation_space=None, action_space=None, *, threads: int = 1):
        try:
            import onnxruntime
        except ImportError as exc:
            raise InputError("running an ONNX policy needs onnxruntime: pip install 'terrain-rl[deploy]'") from exc
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: no such ONNX policy file")
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        try:
            self.session = onnxruntime.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime's own Fail / InvalidProtobuf errors
            raise FileFormatError(f"{self.path}: not a readable ONNX model ({type(exc).__name__}: {exc}); export "
                                  "one with terrain-rl export-policy POLICY.npz -o policy.onnx") from exc
        meta = self.session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
        names = [i.name for i in self.session.get_inputs()]
        if meta is None or names not in (list(INPUTS), list(ROVER_INPUTS)):
            raise FileFormatError(f"{self.path}: an ONNX model, but not a terrain_rl policy (inputs {names}, no "
                                  f"{METADATA_KEY!r} metadata); export one with terrain-rl export-policy")
        self.header = json.loads(meta)
        self.inputs = tuple(names)
        for what, space in (("observation", observation_space), ("action", action_space)):
            if space is not None and describe_space(space) != self.header[f"{what}_space"]:
                raise InputError(f"{self.path} was trained on a different {what} space "
                                 f"({self.header[f'{what}_space']}); this env has {describe_space(space)}")
        self.discrete = self.header["action_space"]["type"] == "Discrete"

    def run(self, observation) -> tuple[np.ndarray, np.ndarray, bool]:
        """(actions, scores, batched) for one observation dict or a batch of them."""
        try:
            arrays = {k: np.asarray(observation[k]) for k in self.inputs}
        except (KeyError, TypeError, IndexError):
            raise InputError(f"an observation of this policy is a dict of {', '.join(self.inputs)}") from None
        batched = arrays["map"].ndim == 4
        feeds = {k: (v if batched else v[None]).astype(np.uint8 if k == "map" else np.float32, copy=False)
                 for k, v in arrays.items()}
        actions, scores = self.session.run(None, feeds)
        return actions, scores, batched

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """``(action, None)``: the deterministic action (an exported actor has no sampling)."""
        if not deterministic:
            raise InputError("an exported ONNX policy acts deterministically; run the .npz policy to sample")
        actions, _, batched = self.run(observation)
        if self.discrete:
            actions = actions.astype(np.int64)
        return (actions if batched else actions[0]), None
