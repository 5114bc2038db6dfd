"""Running the human-like experiment (`hev experiment humanlike`, stage `hevems_pipelines.humanlike`):
the households' splits from the catalog and conf/split/, each household's two SDPs solved (cached)
and its later trips judged, one progress line per unit with an ETA (`Progress`)."""

from __future__ import annotations

import time

from omegaconf import OmegaConf

from hevems_cli.catalog import read_catalog
from hevems_cli.cycles import load_trip
from hevems_cli.errors import HevError
from hevems_cli.evaluation import households as hl
from hevems_cli.paths import CONF_DIR
from hevems_cli.sdp.cache import solve_cached

# seconds a unit is guessed to take before one of its kind has run (2 shared cores, warm numba cache)
GUESS_S = {"own": 15.0, "others": 60.0, "trip": 8.0, "agent_train": 300.0, "agent_trip": 10.0}


def fmt_s(s: float) -> str:
    s = max(0.0, float(s))
    return f"{int(s // 60)}m{int(s % 60):02d}s" if s >= 60 else f"{s:.0f}s"


class Progress:
    """One line per finished unit: [done/total] what, its time, elapsed, ETA (per-kind mean so far)."""

    def __init__(self, kinds: list[str], log):
        self.todo = list(kinds)
        self.done: dict[str, list[float]] = {}
        self.t0 = time.perf_counter()
        self.n = len(kinds)
        self.log = log

    def eta_s(self) -> float:
        means = {k: sum(v) / len(v) for k, v in self.done.items()}
        return sum(means.get(k, GUESS_S.get(k, 10.0)) for k in self.todo)

    def step(self, kind: str, what: str, wall_s: float) -> None:
        self.todo.remove(kind)
        self.done.setdefault(kind, []).append(wall_s)
        i = self.n - len(self.todo)
        self.log(f"[{i}/{self.n}] {what}: {wall_s:.1f} s; elapsed {fmt_s(time.perf_counter() - self.t0)}, "
                 f"ETA {fmt_s(self.eta_s())}")


def split_file(cfg: hl.HumanlikeConfig) -> dict:
    path = CONF_DIR / "split" / f"{cfg.split}.yaml"
    if not path.is_file():
        raise HevError(f"split: no split '{cfg.split}' ({path} not found)")
    return OmegaConf.to_container(OmegaConf.load(path))


def plan(cfg: hl.HumanlikeConfig) -> tuple[list[hl.HouseholdSplit], dict[str, str]]:
    """The splits of the configured households (checked), and the households skipped and why."""
    catalog = read_catalog(cfg.driver.catalog_dir)
    raw = split_file(cfg)
    households = [str(h) for h in (cfg.households or raw.get("held_out_households") or [])]
    if not households:
        raise HevError(f"households: empty and conf/split/{cfg.split}.yaml has no held_out_households")
    splits, skipped = hl.split_households(catalog, cfg, households, [str(t) for t in raw.get("train") or []])
    start = dict(zip(catalog.trip_id.astype(str), catalog.start_time.astype(str), strict=True))
    house = {str(r.trip_id): hl.household_of(r.vehicle_id) for r in catalog.itertuples(index=False)}
    for s in splits:
        hl.check_split(s, start, house)
    return splits, skipped


def solve(cfg, trips: tuple[str, ...]):
    cycles = [load_trip(cfg.driver.catalog_dir, t) for t in trips]
    model, res, hit, _ = solve_cached(cfg.vehicle, cycles, cfg.problem, cfg.driver, cfg.sdp,
                                      use_cache=bool(cfg.sdp.cache), progress=False)
    return model, res, hit


def run_household(cfg, pt, s: hl.HouseholdSplit, prog: Progress) -> list[dict]:
    """Both SDPs of one household, then every later trip judged (one row each)."""
    # the DP and scoring imports, only when running
    from hevems_cli.evaluation.household_judge import judge_trip

    solutions, solved = {}, {}
    for side, trips in (("own", s.earlier), ("others", s.others)):
        t0 = time.perf_counter()
        model, res, hit = solve(cfg, trips)
        solutions[side] = (model, res)
        solved.update({f"{side}_data_steps": int(model.visits.sum()), f"{side}_sweeps": int(res.iterations),
                       f"{side}_bound_g": float(res.error_bound_g), f"{side}_residual_g": float(res.residual_g),
                       f"{side}_converged": bool(res.converged),
                       f"{side}_expected_steps_max": float(res.expected_steps_max)})
        prog.step(side, f"{s.household}: SDP from {side} ({len(trips)} trips, {int(model.visits.sum())} steps; "
                  f"{res.iterations} sweeps, residual {res.residual_g:.2e} g, bound {res.error_bound_g:.3g} g, longest "
                  f"expected trip {res.expected_steps_max:.0f} steps{', cached' if hit else ''})",
                  time.perf_counter() - t0)
    rows = []
    for trip in s.later:
        t0 = time.perf_counter()
        row = {"household": s.household, **judge_trip(pt, load_trip(cfg.driver.catalog_dir, trip), cfg, solutions),
               **solved}
        rows.append(row)
        prog.step("trip", f"{s.household}: {trip} ({row['steps']} s): % of DP own {row['own_pct_of_dp']:.2f}, "
                  f"others {row['others_pct_of_dp']:.2f}", time.perf_counter() - t0)
    return rows
