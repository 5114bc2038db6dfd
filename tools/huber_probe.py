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


def huber_td_loss(td: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    return (w * F.huber_loss(td, torch.zeros_like(td), reduction="none", delta=1.0)).mean()


if __name__ == "__main__":
    if os.environ.get("HUBER") == "1":
        D.DDPG._td_loss = staticmethod(huber_td_loss)
    sys.argv = ["paper_variants.py", *sys.argv[1:]]
    runpy.run_path(os.path.join(os.path.dirname(__file__), "paper_variants.py"), run_name="__main__")
