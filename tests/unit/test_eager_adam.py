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
