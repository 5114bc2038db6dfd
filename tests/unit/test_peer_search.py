"""`hev bench peers --search`: a sampled trial reaches our agent's config and SB3's arguments as
sampled, the verdict compares the tuned rows, and (with optuna and SB3 installed) a study continues
where it stopped."""

import importlib.util

import pytest

from hevems_cli.bench import peer_search as ps
from hevems_cli.configs import compose_typed

HAS_PEERS = importlib.util.find_spec("stable_baselines3") is not None
HAS_OPTUNA = importlib.util.find_spec("optuna") is not None

PARAMS = {"gamma": 0.98, "learning_rate": 3e-4, "batch_size": 256, "buffer_size": 100_000, "tau": 0.02,
          "noise_type": "ornstein-uhlenbeck", "noise_std": 0.4, "net_arch": "big", "updates_per_step": 0.5}


def test_ours_overrides_compose_to_the_sampled_values():
    cfg = compose_typed("train", ["experiment=paper", "agent=ddpg", *ps.ours_overrides(PARAMS)])
    a = cfg.agent
    assert (a.gamma, a.lr_actor, a.lr_critic, a.batch_size, a.memory_size, a.tau) == (0.98, 3e-4, 3e-4, 256, 100_000, 0.02)
    assert (str(a.noise), a.noise_std, a.noise_std_final, list(a.hidden)) == ("ou", 0.4, 0.1, [400, 300])
    assert a.updates_per_step == 0.5


def test_no_noise_is_a_zero_std_for_ours():
    cfg = compose_typed("train", ["experiment=paper", "agent=ddpg", *ps.ours_overrides({**PARAMS, "noise_type": None})])
    assert cfg.agent.noise_std == 0.0 and cfg.agent.noise_std_final == 0.0


@pytest.mark.skipif(not HAS_PEERS, reason="needs the optional extra .[peers]")
def test_sb3_kwargs_follow_rl_zoo():
    """train_freq steps then as many gradient steps; the noise's class and std; no noise: none given."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    kw = ps.sb3_kwargs({**PARAMS, "train_freq": 16})
    assert (kw["train_freq"], kw["gradient_steps"], kw["policy_kwargs"]) == (16, 16, {"net_arch": [400, 300]})
    assert isinstance(kw["action_noise"], OrnsteinUhlenbeckActionNoise)
    normal = ps.sb3_kwargs({**PARAMS, "train_freq": 1, "noise_type": "normal"})["action_noise"]
    assert isinstance(normal, NormalActionNoise) and float(normal._sigma[0]) == 0.4
    assert "action_noise" not in ps.sb3_kwargs({**PARAMS, "train_freq": 1, "noise_type": None})


def _result(method, cost):
    row = {"method": method, "cost_vs_dp_pct": cost}
    return {"method": method, "best_row": row}


def test_verdict_names_the_lower_tuned_cost():
    line = ps.verdict([_result("ours ddpg", 40.0), _result("SB3 TD3", 35.0), _result("SB3 DDPG", 90.0)])
    assert line.startswith("tuned against tuned: SB3 lower") and "SB3 TD3 +35.0" in line and "ours ddpg +40.0" in line
    assert ps.verdict([_result("ours ddpg", 40.0)]).startswith("no comparison")


@pytest.mark.skipif(not (HAS_PEERS and HAS_OPTUNA), reason="needs the optional extras .[peers] and .[search]")
def test_search_continues_its_study(tmp_path, capsys):
    """One trial, then the same command asked for two: the study holds two trials, the second run
    ran one (and not the seed-settings row again), and the best row is the best completed trial's."""
    first = ps.main(1, episodes=1, out_dir=str(tmp_path), methods=("ours ddpg",))
    second = ps.main(2, episodes=1, out_dir=str(tmp_path), methods=("ours ddpg",))
    r1, r2 = first["results"][0], second["results"][0]
    assert (r1["trials"], r2["trials"]) == (1, 2)
    assert r2["best_row"]["cost_vs_dp_pct"] == min(r2["values"])
    assert r2["seed_row"] == r1["seed_row"]
    assert capsys.readouterr().err.count("ours ddpg: trial") == 2
