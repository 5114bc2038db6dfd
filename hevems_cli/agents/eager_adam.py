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

The agents' case, the fused kernel on CPU tensors of one dtype, once every state exists, goes
straight to that kernel: `torch._foreach_add_` on the steps, then `torch._fused_adam_`, with the
arguments `torch.optim.adam._fused_adam` hands it. torch's way there (grouping the tensors by device
and dtype, the dispatch decorators, the lazy-state checks, the profiler spans) made a `step` and a
`zero_grad` on a 32x32 network take 130 us, now 66 (medians of 7 repeats of 4000 calls); a DDPG
update makes two of each. Anything else (the first step, amsgrad, a tensor lr, AdamW's decoupled
decay, a grad scaler, another device) takes torch's own path. `zero_grad(set_to_none=True)` sets each `.grad` to None, as torch's does; it and `step`
run without torch's `record_function` spans (seen only by torch.profiler; about 25 us of a step),
and `step` takes torch's wrapper, span and step hooks, whenever a step hook is registered.
"""

from __future__ import annotations

import torch
from torch.optim import Adam, Optimizer
from torch.optim.optimizer import _global_optimizer_post_hooks, _global_optimizer_pre_hooks


def _undecorated(fn):
    return getattr(fn, "__wrapped__", fn)


class _EagerOptimizer(Optimizer):
    """Between Adam and Optimizer in EagerAdam's MRO, so that Adam's `super().__init__` and its
    calls of the bookkeeping methods land here."""

    def __init__(self, params, defaults):
        _undecorated(Optimizer.__init__)(self, params, defaults)

    def _patch_step_function(self) -> None:
        # torch wraps the class's `step` once, for good, in a profiler span and the step hooks
        # (`Optimizer.profile_hook_step`); EagerAdam.step takes that wrapper only when a hook is set
        self._zero_grad_profile_name = f"Optimizer.zero_grad#{self.__class__.__name__}.zero_grad"

    def add_param_group(self, param_group):
        return _undecorated(Optimizer.add_param_group)(self, param_group)

    def zero_grad(self, set_to_none: bool = True):
        if not set_to_none:
            return _undecorated(Optimizer.zero_grad)(self, set_to_none)
        for group in self.param_groups:
            for p in group["params"]:
                p.grad = None
        return None

    def state_dict(self):
        return _undecorated(Optimizer.state_dict)(self)

    def load_state_dict(self, state_dict):
        return _undecorated(Optimizer.load_state_dict)(self, state_dict)


class EagerAdam(Adam, _EagerOptimizer):
    """torch.optim.Adam (same arguments) for eager training."""

    def step(self, closure=None):
        if (_global_optimizer_pre_hooks or self._optimizer_step_pre_hooks or self._optimizer_step_post_hooks
                or _global_optimizer_post_hooks):
            return Optimizer.profile_hook_step(EagerAdam._step)(self, closure)
        return self._step(closure)

    def _step(self, closure=None):
        with torch.no_grad():
            if closure is None and self._fused_cpu_ready():
                for group in self.param_groups:
                    self._fused_cpu_step(group)
                return None
            return _undecorated(Adam.step)(self, closure)

    def _fused_cpu_ready(self) -> bool:
        """Whether `torch.optim.Adam.step` would reach `torch._fused_adam_` with every tensor in one
        device-and-dtype group and no state left to create."""
        if getattr(self, "grad_scale", None) is not None or getattr(self, "found_inf", None) is not None:
            return False
        dtypes = set()
        for group in self.param_groups:
            if (not group["fused"] or group["amsgrad"] or group["capturable"] or group["differentiable"]
                    or group["decoupled_weight_decay"] or torch.is_tensor(group["lr"])
                    or any(torch.is_tensor(b) for b in group["betas"])):
                return False
            for p in group["params"]:
                if p.grad is None:
                    continue
                if p.device.type != "cpu" or p.grad.is_sparse or p.is_complex() or not self.state[p]:
                    return False
                dtypes.add(p.dtype)
        return len(dtypes) <= 1

    def _fused_cpu_step(self, group) -> None:
        params = [p for p in group["params"] if p.grad is not None]
        if not params:
            return
        states = [self.state[p] for p in params]
        steps = [s["step"] for s in states]
        beta1, beta2 = group["betas"]
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(params, [p.grad for p in params], [s["exp_avg"] for s in states],
                           [s["exp_avg_sq"] for s in states], [], steps, amsgrad=False, lr=group["lr"],
                           beta1=beta1, beta2=beta2, weight_decay=group["weight_decay"], eps=group["eps"],
                           maximize=group["maximize"], grad_scale=None, found_inf=None)
