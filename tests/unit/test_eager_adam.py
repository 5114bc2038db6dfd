"""EagerAdam is torch.optim.Adam to the bit: the same weights and optimiser state after the same
steps, a state_dict either one loads (checkpoints written before it resume after it), for the
fused kernel the agents use and for torch's default (the single-tensor loop on CPU)."""

from __future__ import annotations

import pytest
import torch

from hevems_cli.agents.eager_adam import EagerAdam


def _train(cls, fused, steps: int = 40, swap_state_at: int | None = None, other=None):
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.ReLU(), torch.nn.Linear(16, 1))
    opt = cls(net.parameters(), lr=3e-3, fused=fused)
    x, y = torch.randn(64, 5), torch.randn(64, 1)
    for i in range(steps):
        opt.zero_grad()
        ((net(x) - y) ** 2).mean().backward()
        opt.step()
        if i == swap_state_at:  # continue from the state the other class wrote
            fresh = other(net.parameters(), lr=3e-3, fused=fused)
            fresh.load_state_dict(opt.state_dict())
            opt = fresh
    return [p.detach().clone() for p in net.parameters()], opt.state_dict()


def _same(a, b) -> bool:
    (wa, sa), (wb, sb) = a, b
    if not all(torch.equal(p, q) for p, q in zip(wa, wb, strict=True)):
        return False
    if sa["param_groups"] != sb["param_groups"] or sa["state"].keys() != sb["state"].keys():
        return False
    return all(torch.equal(sa["state"][k][n], sb["state"][k][n]) for k in sa["state"] for n in sa["state"][k])


@pytest.mark.parametrize("fused", [True, None])
def test_the_same_steps_give_the_same_weights_and_state_as_torch_adam(fused):
    assert _same(_train(EagerAdam, fused), _train(torch.optim.Adam, fused))


@pytest.mark.parametrize("fused", [True, None])
def test_a_state_dict_of_either_resumes_in_the_other(fused):
    reference = _train(torch.optim.Adam, fused)
    assert _same(_train(torch.optim.Adam, fused, swap_state_at=15, other=EagerAdam), reference)
    assert _same(_train(EagerAdam, fused, swap_state_at=15, other=torch.optim.Adam), reference)


def test_it_is_a_torch_adam():
    opt = EagerAdam([torch.nn.Parameter(torch.zeros(3))], lr=1e-3)
    assert isinstance(opt, torch.optim.Adam) and opt.defaults["lr"] == 1e-3


def _train_groups(cls, steps: int = 30, **options):
    """Two parameter groups of their own learning rates, one weight that never gets a gradient
    (torch skips it: no state, no change), and the options under test."""
    torch.manual_seed(1)
    net = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 1))
    frozen = torch.nn.Parameter(torch.randn(3))
    opt = cls([{"params": [*net[0].parameters(), frozen], "lr": 1e-2}, {"params": net[2].parameters()}],
              lr=2e-3, fused=True, **options)
    x, y = torch.randn(32, 4), torch.randn(32, 1)
    for _ in range(steps):
        opt.zero_grad()
        ((net(x) - y) ** 2).mean().backward()
        opt.step()
    return [p.detach().clone() for p in [*net.parameters(), frozen]], opt.state_dict()


@pytest.mark.parametrize("options", [{}, {"weight_decay": 0.05}, {"maximize": True}, {"amsgrad": True},
                                     {"betas": (0.8, 0.95), "eps": 1e-6}, {"decoupled_weight_decay": True,
                                                                           "weight_decay": 0.1}])
def test_groups_options_and_a_weight_without_gradient_match_torch_adam(options):
    assert _same(_train_groups(EagerAdam, **options), _train_groups(torch.optim.Adam, **options))


def test_after_the_first_step_the_fused_kernel_is_called_directly(monkeypatch):
    """torch's path (`torch.optim.adam._fused_adam`) is taken once, to create the state; later steps
    call the kernel themselves, and still match torch.optim.Adam (the tests above)."""
    import torch.optim.adam as torch_adam

    through_torch = []
    real = torch_adam._fused_adam
    monkeypatch.setattr(torch_adam, "_fused_adam", lambda *a, **k: (through_torch.append(1), real(*a, **k)))
    _train(EagerAdam, True, steps=10)
    assert len(through_torch) == 1
    through_torch.clear()
    _train(torch.optim.Adam, True, steps=10)
    assert len(through_torch) == 10


def test_step_hooks_run_as_under_torch_adam():
    """The step hooks of the instance and the global ones run once a step, pre before post."""
    from torch.optim.optimizer import register_optimizer_step_pre_hook

    def calls(cls) -> list[str]:
        seen: list[str] = []
        param = torch.nn.Parameter(torch.ones(2))
        opt = cls([param], lr=0.1, fused=True)
        opt.register_step_pre_hook(lambda o, a, k: seen.append("pre"))
        opt.register_step_post_hook(lambda o, a, k: seen.append("post"))
        handle = register_optimizer_step_pre_hook(lambda o, a, k: seen.append("global"))
        try:
            for _ in range(2):
                param.grad = torch.ones(2)
                opt.step()
        finally:
            handle.remove()
        return seen

    assert calls(EagerAdam) == calls(torch.optim.Adam) == ["global", "pre", "post"] * 2
