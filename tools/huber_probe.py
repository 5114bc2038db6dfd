"""`tools/paper_variants.py` with the DDPG critic's squared TD error replaced by the Huber loss
(SB3 DQN's, delta 1 g) when HUBER=1 (docs/train.md, "The seed's settings"). A probe, not a key:

    CYCLE=cycle1 HUBER=1 python tools/huber_probe.py 2 150 1 'huber=ddpg_expert'
"""
import os
import runpy
import sys

import torch
import torch.nn.functional as F

from hevems_cli.agents import ddpg as D


def huber_critic_step(self, obs, batch, w):
    c = self.cfg
    u, next_obs = torch.as_tensor(batch["action"]), torch.as_tensor(batch["next_obs"])
    with torch.no_grad():
        target = torch.as_tensor(batch["reward"]) + c.gamma * (1.0 - torch.as_tensor(batch["done"])) \
            * self.critic_target(next_obs, self.actor_target(next_obs))
    q = self.critic(obs, u)
    loss = (w * F.huber_loss(q, target, reduction="none", delta=1.0)).mean()
    self.critic_opt.zero_grad()
    loss.backward()
    if c.grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(self.critic.parameters(), c.grad_clip)
    self.critic_opt.step()
    self._last_critic_loss = loss.item()
    return target - q


if __name__ == "__main__":
    if os.environ.get("HUBER") == "1":
        D.DDPG._critic_step = huber_critic_step
    sys.argv = ["paper_variants.py", *sys.argv[1:]]
    runpy.run_path(os.path.join(os.path.dirname(__file__), "paper_variants.py"), run_name="__main__")
