"""The batched grid env split over worker processes: the rovers' LIDAR stops run on every core.

A step of :class:`~terrain_rl.envs.vector.RoverGridVectorEnv` is one compiled call for all rovers, but each rover
that stops to scan runs the sense pipeline (cast, error model, fusion, decision), and those stops take most of a
step's time. Half of that pipeline is Python, so threads would queue on the interpreter lock; processes do not.
:class:`ShardedVectorEnv` holds ``workers`` processes, each with a ``RoverGridVectorEnv`` of its share of the
rovers, and steps them all at once: one pipe message out and one back per worker and step.

Seeding: ``reset(seed=s)`` seeds worker k with the k-th child of ``numpy.random.SeedSequence(s)``, so a seed gives
the same rollouts for a given number of workers (not across numbers of workers: the rovers' streams differ).

Faults: a worker that dies (killed, out of memory) or does not answer within ``timeout`` seconds stops the env
with :class:`EnvWorkerError`, naming the worker, its rovers and its exit code; bad input in a worker (an
action out of range) comes back as the worker's :class:`~terrain_rl.errors.InputError`. Workers are spawned,
never forked (a fork would copy the parent's OpenMP and BLAS threads), and exit with their parent.
"""

from __future__ import annotations

import multiprocessing
import traceback

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import InputError, TerrainRLError
from .base import action_count
from .vector import checked_actions, rover_options

#: Seconds a worker may take for one reset or step before the env gives up on it (a reset may build worlds).
DEFAULT_TIMEOUT_S = 300.0


class EnvWorkerError(TerrainRLError, RuntimeError):
    """A worker process of a :class:`ShardedVectorEnv` died or stopped answering."""


def _worker(conn, env_id: str, num_envs: int, kwargs: dict) -> None:
    from . import make_vector_env
    from .sensing import set_scan_threads

    set_scan_threads(1)  # the workers are the parallelism: threads inside each would share the same cores
    try:
        env = make_vector_env(env_id, num_envs, **kwargs)
    except InputError as exc:
        conn.send(("input_error", str(exc)))
        return
    except Exception:  # noqa: BLE001  (anything else is reported whole to the parent, then the worker ends)
        conn.send(("error", traceback.format_exc()))
        return
    conn.send(("ok", (env.single_observation_space, env.single_action_space, env.cfg)))
    while True:
        try:
            command, args = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if command == "close":
            conn.send(("ok", None))
            return
        try:
            if command == "reset":
                result = env.reset(seed=args[0], options=args[1])
            elif command == "step":
                result = env.step(args[0])
            elif command == "render":
                result = env.render()
            else:
                raise InputError(f"unknown worker command {command!r}")
            conn.send(("ok", result))
        except InputError as exc:
            conn.send(("input_error", str(exc)))
        except Exception:  # noqa: BLE001
            conn.send(("error", traceback.format_exc()))


class ShardedVectorEnv(VectorEnv):
    """``num_envs`` rovers of a grid env (``TerrainRL/RoverGrid-v0`` or ``-v1``) over ``workers`` processes.

    Observations, actions, rewards and ``infos`` are those of :class:`~terrain_rl.envs.vector.RoverGridVectorEnv`
    with the same rovers (autoreset ``SAME_STEP``, ``final_obs`` / ``final_info`` masked by ``_final_obs``);
    rover i lives in worker ``i * workers // num_envs`` … in contiguous blocks.

    Args:
        env_id: the grid env's id.
        num_envs: rovers in all (≥ workers).
        workers: processes (≥ 1).
        timeout: seconds a worker may take for one call before :class:`EnvWorkerError`.
        **kwargs: the env's arguments, as for the unsharded env.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, env_id: str, num_envs: int, workers: int = 2, *, timeout: float = DEFAULT_TIMEOUT_S,
                 render_mode: str | None = None, **kwargs):
        self._conns, self._processes = [], []
        self.closed = True  # nothing to close until the workers start
        for name, value, low in (("num_envs", num_envs, 1), ("workers", workers, 1)):
            if int(value) != value or value < low:
                raise InputError(f"{name} must be a whole number ≥ {low}, got {value!r}")
        if workers > num_envs:
            raise InputError(f"workers ({workers}) must not exceed num_envs ({num_envs}): each worker needs a rover")
        if not timeout > 0:
            raise InputError(f"timeout must be a positive number of seconds, got {timeout!r}")
        self.env_id, self.num_envs, self.workers, self.timeout = env_id, int(num_envs), int(workers), float(timeout)
        self.render_mode = render_mode
        blocks = np.array_split(np.arange(self.num_envs), self.workers)
        self.blocks = [(int(b[0]), int(b[-1]) + 1) for b in blocks]
        context = multiprocessing.get_context("spawn")
        self.closed = False
        try:
            for lo, hi in self.blocks:
                parent, child = context.Pipe()
                process = context.Process(target=_worker, args=(child, env_id, hi - lo, {**kwargs,
                                          "render_mode": render_mode}), daemon=True, name=f"rover-env-{lo}-{hi}")
                process.start()
                child.close()
                self._conns.append(parent)
                self._processes.append(process)
            answers = self._answers()
        except BaseException:
            self._stop()
            raise
        self.single_observation_space, self.single_action_space, self.cfg = answers[0]
        self._arcs = action_count(self.cfg)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    # --- messages
    def _what(self, k: int) -> str:
        lo, hi = self.blocks[k]
        return f"rover env worker {k} (rovers {lo}–{hi - 1}, pid {self._processes[k].pid})"

    def _receive(self, k: int):
        conn, process = self._conns[k], self._processes[k]
        what = self._what(k)
        try:
            ready = conn.poll(self.timeout)
        except (EOFError, OSError):
            ready = False
        if not ready:
            died = not process.is_alive()
            self._stop()
            if died:
                raise EnvWorkerError(f"{what} died (exit code {process.exitcode}); the env is closed: make a new "
                                     "one (if it was killed for memory, use fewer rovers per worker)")
            raise EnvWorkerError(f"{what} did not answer within {self.timeout:g} s; the env is closed: make a new "
                                 "one, with a longer timeout if its resets build many large terrains")
        try:
            status, payload = conn.recv()
        except (EOFError, OSError):
            self._stop()
            raise EnvWorkerError(f"{what} died (exit code {process.exitcode}) mid-answer; the env is closed: "
                                 "make a new one") from None
        if status == "error":
            self._stop()
            raise EnvWorkerError(f"{what} failed; the env is closed:\n{payload}")
        return status, payload

    def _call(self, messages) -> list:
        if self.closed:
            raise EnvWorkerError("this ShardedVectorEnv is closed; make a new one")
        for k, message in enumerate(messages):
            try:
                self._conns[k].send(message)
            except (BrokenPipeError, OSError):
                self._stop()
                self._processes[k].join(timeout=5)
                raise EnvWorkerError(f"{self._what(k)} is gone (exit code {self._processes[k].exitcode}); the env "
                                     "is closed: make a new one") from None
        return self._answers()

    def _answers(self) -> list:
        """Every worker's answer, read before any is raised (a pipe left unread would answer the next call)."""
        answers = [self._receive(k) for k in range(self.workers)]
        for status, payload in answers:
            if status == "input_error":
                raise InputError(payload)
        return [payload for _, payload in answers]

    # --- the VectorEnv API
    def reset(self, *, seed=None, options=None):
        seeds = [None] * self.workers if seed is None else \
            [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(int(seed)).spawn(self.workers)]
        results = self._call([("reset", (seeds[k], rover_options(options, self.num_envs, slice(*self.blocks[k]))))
                              for k in range(self.workers)])
        return _concat([r[0] for r in results]), {}

    def step(self, actions):
        actions = np.asarray(actions)
        if len(actions) != self.num_envs:
            raise InputError(f"expected {self.num_envs} actions, one per rover, got {len(actions)}")
        checked_actions(self.cfg, self.num_envs, actions, self._arcs)  # here, so that no worker steps on a bad batch
        results = self._call([("step", (actions[lo:hi],)) for lo, hi in self.blocks])
        obs = _concat([r[0] for r in results])
        reward, terminated, truncated = (np.concatenate([r[j] for r in results]) for j in (1, 2, 3))
        return obs, reward, terminated, truncated, _merge_infos([r[4] for r in results], [r[0] for r in results])

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._call([("render", ())] * self.workers)[0]

    def _stop(self) -> None:
        for process in self._processes:
            if process.is_alive():
                process.kill()
        for process in self._processes:
            process.join(timeout=5)
        for conn in self._conns:
            conn.close()
        self.closed = True

    def close(self, **kwargs) -> None:
        if self.closed:
            return
        for conn in self._conns:
            try:
                conn.send(("close", ()))
            except (BrokenPipeError, OSError):
                pass
        for process in self._processes:
            process.join(timeout=5)
        self._stop()

    def __del__(self):
        if not self.__dict__.get("closed", True):
            self.close()


def _concat(parts: list[dict]) -> dict:
    return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}


def _merge_infos(infos: list[dict], observations: list[dict]) -> dict:
    """One vector env's ``infos`` from the workers': per-rover arrays joined; ``final_obs`` / ``final_info`` of a
    worker with no ended episode are its current values, masked out by ``_final_obs`` / ``_final_info``."""
    merged = {key: np.concatenate([i[key] for i in infos]) for key in infos[0]
              if key not in ("final_obs", "_final_obs", "final_info", "_final_info")}
    if any("final_obs" in i for i in infos):
        masks = [i.get("_final_obs", np.zeros(len(i["status"]), bool)) for i in infos]
        merged["final_obs"] = _concat([i.get("final_obs", o) for i, o in zip(infos, observations, strict=True)])
        merged["_final_obs"] = np.concatenate(masks)
        finals = [i.get("final_info", {k: v for k, v in i.items() if not k.startswith(("final", "_final"))})
                  for i in infos]
        merged["final_info"] = {key: np.concatenate([f[key] for f in finals]) for key in finals[0]}
        merged["_final_info"] = np.concatenate(masks)
    return merged


__all__ = ["DEFAULT_TIMEOUT_S", "EnvWorkerError", "ShardedVectorEnv"]
