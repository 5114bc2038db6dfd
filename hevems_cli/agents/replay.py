"""Experience replay: uniform, and prioritised with a sum tree (Schaul et al. 2016).

Rows hold (obs, action, reward, next_obs, done, expert_action, steps); `expert_action` is the
expert's action for that state in the agent's action units (NaN where there is none) for the
behaviour-cloning term; `steps` is how many env steps the row's reward spans (1; up to n with
n-step returns, `agents.nstep`). The first `permanent` rows are preloaded once (expert transitions) and
never overwritten; the ring of `capacity` rows after them holds the agent's own experience.
Sampling draws from a `numpy.random.Generator` passed in, so a checkpoint that stores the
generator's state resumes the exact same batches.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

FIELDS = ("obs", "action", "reward", "next_obs", "done", "expert", "steps")


class ReplaySamples(NamedTuple):
    """One sampled batch (Stable-Baselines3's `ReplayBufferSamples`, plus what prioritised replay
    needs): the rows' columns (numpy, float32), the rows drawn and their importance weights."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    expert: np.ndarray  # the expert's unit action (NaN: none)
    steps: np.ndarray  # env steps the row's reward spans
    rows: np.ndarray
    weights: np.ndarray


class SumTree:
    """A complete binary tree over `n` leaves (padded to a power of two); node i has children
    2i and 2i+1, the root is node 1 and holds the total priority."""

    def __init__(self, n: int):
        self.n = n
        self.size = 1 << max(1, int(np.ceil(np.log2(max(n, 2)))))
        self.tree = np.zeros(2 * self.size)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    def set(self, idx: np.ndarray, priority: np.ndarray) -> None:
        """Set leaves `idx` to `priority` and refresh their ancestors, level by level."""
        idx = np.asarray(idx, np.int64)
        if idx.size == 0:
            return
        node = idx + self.size
        self.tree[node] = priority
        while node[0] > 1:  # every leaf has the same depth, so all nodes rise level by level
            node = np.unique(node // 2)
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]

    def get(self, idx: np.ndarray) -> np.ndarray:
        return self.tree[np.asarray(idx, np.int64) + self.size]

    def find(self, mass: np.ndarray) -> np.ndarray:
        """For each value in [0, total), the leaf whose prefix-sum interval contains it."""
        mass = np.array(mass, dtype=float)
        node = np.ones(mass.shape, np.int64)
        while node[0] < self.size:  # all paths have the same depth
            left = 2 * node
            go_right = mass >= self.tree[left]
            mass = np.where(go_right, mass - self.tree[left], mass)
            node = np.where(go_right, left + 1, left)
        leaf = node - self.size
        return np.minimum(leaf, self.n - 1)


class ReplayBuffer:
    def __init__(self, obs_dim: int, capacity: int, permanent: int = 0, prioritized: bool = False,
                 alpha: float = 0.6, eps: float = 1e-3):
        self.capacity, self.permanent = int(capacity), int(permanent)
        total = self.capacity + self.permanent
        self.obs = np.zeros((total, obs_dim), np.float32)
        self.next_obs = np.zeros((total, obs_dim), np.float32)
        self.action = np.zeros(total, np.float32)
        self.reward = np.zeros(total, np.float32)
        self.done = np.zeros(total, np.float32)
        self.expert = np.full(total, np.nan, np.float32)
        self.steps = np.ones(total, np.float32)
        self.n_permanent = 0  # preloaded so far
        self.ptr = 0  # next ring slot (0 .. capacity - 1)
        self.n_ring = 0
        self.prioritized, self.alpha, self.eps = prioritized, float(alpha), float(eps)
        self.tree = SumTree(total) if prioritized else None
        self.max_priority = 1.0

    def __len__(self) -> int:
        return self.n_permanent + self.n_ring

    def ready(self, cfg) -> bool:
        """Whether an agent of config `cfg` (learning_starts, batch_size) may learn from it yet."""
        return len(self) >= max(cfg.learning_starts, cfg.batch_size)

    def sample_annealed(self, cfg, rng: np.random.Generator, progress: float) -> ReplaySamples:
        """`sample` of cfg.batch_size, the importance exponent annealed from cfg.per_beta0 to 1 over
        training (`progress` in [0, 1]; only prioritised replay uses it)."""
        beta = cfg.per_beta0 + (1.0 - cfg.per_beta0) * min(1.0, progress)
        return self.sample(cfg.batch_size, rng, beta)

    def _valid_rows(self) -> np.ndarray:
        return np.concatenate([np.arange(self.n_permanent), self.permanent + np.arange(self.n_ring)])

    def _write(self, rows, obs, action, reward, next_obs, done, expert, steps) -> None:
        self.obs[rows], self.action[rows], self.reward[rows] = obs, action, reward
        self.next_obs[rows], self.done[rows] = next_obs, done
        self.expert[rows] = np.nan if expert is None else expert
        self.steps[rows] = 1.0 if steps is None else steps
        if self.tree is not None:
            self.tree.set(rows, np.full(len(rows), self.max_priority ** self.alpha))

    def preload(self, obs, action, reward, next_obs, done, expert=None, steps=None) -> None:
        """Permanent rows (expert transitions), before any `add`."""
        n = len(action)
        if self.n_permanent + n > self.permanent:
            raise ValueError(f"replay: {self.n_permanent + n} permanent rows exceed the {self.permanent} reserved")
        rows = self.n_permanent + np.arange(n)
        self._write(rows, obs, action, reward, next_obs, done, expert, steps)
        self.n_permanent += n

    def add(self, obs, action, reward, next_obs, done, expert=None, steps=None) -> None:
        """A batch of transitions into the ring (oldest overwritten first)."""
        n = len(action)
        rows = self.permanent + (self.ptr + np.arange(n)) % self.capacity
        self._write(rows, obs, action, reward, next_obs, done, expert, steps)
        self.ptr = int((self.ptr + n) % self.capacity)
        self.n_ring = min(self.capacity, self.n_ring + n)

    def sample(self, batch_size: int, rng: np.random.Generator, beta: float = 1.0) -> ReplaySamples:
        """A batch with its rows and importance weights. Uniform: weights 1. Prioritised: stratified
        over the total priority; w_i = (N P(i))^-beta / max_batch w."""
        if self.tree is None:
            valid = self._valid_rows()
            rows = valid[rng.integers(0, len(valid), batch_size)]
            weights = np.ones(batch_size, np.float32)
        else:
            total = self.tree.total
            seg = total / batch_size
            mass = (np.arange(batch_size) + rng.random(batch_size)) * seg
            rows = self.tree.find(np.minimum(mass, np.nextafter(total, 0.0)))
            empty = self.tree.get(rows) <= 0.0  # only by rounding at an interval's edge
            rows[empty] = self._valid_rows()[-1]
            prob = self.tree.get(rows) / total
            w = (len(self) * prob) ** (-beta)
            weights = (w / w.max()).astype(np.float32)
        return ReplaySamples(*(getattr(self, f)[rows] for f in FIELDS), rows=rows, weights=weights)

    def update_priorities(self, rows: np.ndarray, td_error: np.ndarray) -> None:
        if self.tree is None:
            return
        p = np.abs(np.asarray(td_error, float)) + self.eps
        self.max_priority = max(self.max_priority, float(p.max()))
        self.tree.set(rows, p ** self.alpha)

    def state_dict(self) -> dict:
        d = {f: getattr(self, f).copy() for f in FIELDS}
        d.update(n_permanent=self.n_permanent, ptr=self.ptr, n_ring=self.n_ring, max_priority=self.max_priority,
                 tree=None if self.tree is None else self.tree.tree.copy())
        return d

    def load_state_dict(self, d: dict) -> None:
        for f in FIELDS:
            getattr(self, f)[...] = d[f] if f in d else 1.0  # checkpoints before n-step returns: 1 step
        self.n_permanent, self.ptr, self.n_ring = int(d["n_permanent"]), int(d["ptr"]), int(d["n_ring"])
        self.max_priority = float(d["max_priority"])
        if self.tree is not None:
            self.tree.tree[...] = d["tree"]
