"""n-step returns (Sutton 1988; used by Rainbow and D4PG): a stored row spans up to n env steps.

A row then holds R = r_t + gamma r_{t+1} + ... + gamma^(m-1) r_{t+m-1}, the observation m steps
later and `steps` = m, and the TD target is R + gamma^m (1 - done) Q'(s_{t+m}). m = n except at the
end of an episode, where the last n - 1 rows span what is left (the target then does not
bootstrap). With the seed's discount 0.95 the value of charge reaches a one-step critic only
through its own bootstrap; n steps of real reward carry it n times further per update.

`NStepWindow` holds, per env, the last n steps not yet stored; the training loop's rounds end
with every episode done, so a window is empty at every checkpoint.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch


class NStepWindow:
    """Per env, the pending steps; `push` returns the rows that are complete."""

    def __init__(self, n: int, gamma: float, num_envs: int):
        if n < 1:
            raise ValueError(f"n-step returns need n >= 1, got {n}")
        self.n, self.gamma = int(n), float(gamma)
        self.pending: list[deque] = [deque() for _ in range(num_envs)]

    def empty(self) -> bool:
        return not any(self.pending)

    def push(self, envs: np.ndarray, columns: dict[str, np.ndarray], reward: np.ndarray, next_obs: np.ndarray,
             done: np.ndarray) -> dict[str, np.ndarray] | None:
        """One step of the envs `envs` (row j of every array belongs to env envs[j]): `columns` are
        the per-row values kept as they are (obs, action, ...). Returns the completed rows, with
        `reward` (the n-step return), `next_obs`, `done` and `steps` added; None when none completed."""
        out: list[tuple[dict, float, np.ndarray, float, int]] = []
        for j, e in enumerate(np.asarray(envs, int)):
            window = self.pending[e]
            window.append(({k: v[j] for k, v in columns.items()}, float(reward[j])))
            if done[j]:
                while window:
                    out.append(self._row(window, next_obs[j], 1.0))
                    window.popleft()
            elif len(window) == self.n:
                out.append(self._row(window, next_obs[j], 0.0))
                window.popleft()
        if not out:
            return None
        rows = {k: np.stack([r[0][k] for r in out]) for k in columns}
        rows.update(reward=np.array([r[1] for r in out], np.float32), next_obs=np.stack([r[2] for r in out]),
                    done=np.array([r[3] for r in out], np.float32), steps=np.array([r[4] for r in out], np.float32))
        return rows

    def _row(self, window: deque, next_obs: np.ndarray, done: float) -> tuple[dict, float, np.ndarray, float, int]:
        """The first pending step's row: its columns and the discounted sum of the window's rewards."""
        ret = 0.0
        for k, (_, r) in enumerate(window):
            ret += self.gamma ** k * r
        return window[0][0], ret, next_obs, done, len(window)


def episode_rows(n: int, gamma: float, columns: dict[str, np.ndarray], reward: np.ndarray, next_obs: np.ndarray,
                 done: np.ndarray) -> dict[str, np.ndarray]:
    """A whole recorded episode (e.g. an expert's) as n-step rows: the same rows, in the same
    order, as pushing it step by step through a window."""
    window = NStepWindow(n, gamma, 1)
    parts = [window.push(np.zeros(1, int), {k: v[t:t + 1] for k, v in columns.items()}, reward[t:t + 1],
                         next_obs[t:t + 1], done[t:t + 1]) for t in range(len(reward))]
    parts = [p for p in parts if p is not None]
    if not window.empty():
        raise ValueError("episode_rows: the episode does not end with done")
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def bootstrap_discount(cfg, batch) -> torch.Tensor:  # batch: a `replay.ReplaySamples`
    """gamma^m (1 - done) of the TD target, m the steps a row spans (one-step rows: gamma (1 - done),
    computed as before n-step returns existed, so one-step runs are unchanged to the bit)."""
    not_done = 1.0 - torch.as_tensor(batch.done)
    if cfg.n_step == 1:
        return cfg.gamma * not_done
    return torch.pow(torch.tensor(cfg.gamma, dtype=torch.float32), torch.as_tensor(batch.steps)) * not_done
