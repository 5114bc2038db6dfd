"""`EagerAdam`: torch.optim.Adam, the same class, kernels and state, without importing torch._dynamo.

torch's `Optimizer` wraps `__init__`, `add_param_group`, `zero_grad`, `state_dict` and
`load_state_dict` in `torch._disable_dynamo`, and `Adam.step` in `_use_grad_for_differentiable`;
each imports `torch._dynamo` on its first call (torch 2.13: 2.2-3.0 s of CPU, sympy and the
tracer), only so that `torch.compile` does not trace into them. Nothing here is compiled, so in a
`hev train` process that import is a fifth of the start-up for nothing. `EagerAdam` calls the
functions those decorators wrap (`__wrapped__`, set by functools.wraps), `step` under
`torch.no_grad()` as the wrapper does for a non-differentiable optimiser. The arithmetic is
torch's own, so the weights, the optimiser state and its `state_dict` (checkpoints) are
bit-identical to torch.optim.Adam's (tests/unit/test_eager_adam.py). Should a torch release drop
`__wrapped__`, the decorated function is called as before: slower, never different.
"""

from __future__ import annotations

import torch
from torch.optim import Adam, Optimizer


def _undecorated(fn):
    return getattr(fn, "__wrapped__", fn)


class _EagerOptimizer(Optimizer):
    """Between Adam and Optimizer in EagerAdam's MRO, so that Adam's `super().__init__` and its
    calls of the bookkeeping methods land here."""

    def __init__(self, params, defaults):
        _undecorated(Optimizer.__init__)(self, params, defaults)

    def add_param_group(self, param_group):
        return _undecorated(Optimizer.add_param_group)(self, param_group)

    def zero_grad(self, set_to_none: bool = True):
        return _undecorated(Optimizer.zero_grad)(self, set_to_none)

    def state_dict(self):
        return _undecorated(Optimizer.state_dict)(self)

    def load_state_dict(self, state_dict):
        return _undecorated(Optimizer.load_state_dict)(self, state_dict)


class EagerAdam(Adam, _EagerOptimizer):
    """torch.optim.Adam (same arguments) for eager training."""

    def step(self, closure=None):
        with torch.no_grad():
            return _undecorated(Adam.step)(self, closure)
