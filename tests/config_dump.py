"""Every stage's composed config for every option of every config group (and a few combinations),
as plain JSON: `python -m tests.config_dump OUT.json`.

A tool for refactoring conf/ and the schemas: dump before, edit, dump after, and compare the two
files byte for byte (the composed configs must not move). Also dumps what is read from conf/
outside Hydra's composition: each ingest source as `source=all` loads it (`ingest.batch.load_source`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from omegaconf import OmegaConf

from hevems_cli.configs import compose_typed
from hevems_cli.paths import CONF_DIR


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def plain(cfg) -> dict:
    """A typed config as JSON-able values; the agent node's schema class is kept too."""
    out = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True, enum_to_str=True)
    if hasattr(cfg, "agent"):
        out["agent"]["__schema__"] = type(cfg.agent).__name__
    return out


def cases() -> list[tuple[str, list[str]]]:
    """(stage, overrides) of every composition dumped."""
    out: list[tuple[str, list[str]]] = []
    for stage in ("simulate", "dp", "eval", "train"):
        out.append((stage, []))
        out += [(stage, [f"vehicle={v}"]) for v in options("vehicle")]
        out += [(stage, [f"cycle={c}"]) for c in options("cycle")]
        out += [(stage, [f"+sensitivity={s}"]) for s in options("sensitivity")]
    out += [("simulate", [f"controller={c}"]) for c in options("controller")]
    out += [("simulate", ["controller=ecms", "vehicle=prius_jpn_advisor", "cycle=cycle1"])]
    out += [("ingest", [f"source={s}"]) for s in options("ingest/source")]
    for agent in options("agent"):
        out.append(("train", [f"agent={agent}"]))
        out += [("train", [f"agent={agent}", f"experiment={x}"]) for x in options("experiment")]
        out += [("train", [f"agent={agent}", f"expert={e}"]) for e in options("expert")]
    out += [("train", ["agent=ddpg_expert", f"+ablation={a}"]) for a in options("ablation")]
    out += [("train", ["agent=ddpg_expert", "+ablation=no_bc", "experiment=paper", "cycle=cycle1"]),
            ("train", ["agent=dql", "experiment=smoke", "vehicle=prius_battery_table", "+sensitivity=voc150"]),
            ("train", ["agent=ddpg", "experiment=paper", "agent.noise=ou", "vehicle=prius_jpn_advisor"])]
    return out


def dump() -> dict:
    from hevems_cli.ingest.batch import load_source

    composed = {" ".join([stage, *over]) or stage: plain(compose_typed(stage, over)) for stage, over in cases()}
    loaded = {f"load_source {s}": OmegaConf.to_container(OmegaConf.structured(load_source(s)), enum_to_str=True)
              for s in options("ingest/source") if s != "all"}
    return {**composed, **loaded}


def main(path: str) -> None:
    text = json.dumps(dump(), indent=1, sort_keys=True)
    Path(path).write_text(text + "\n", encoding="utf-8")
    print(f"{path}: {text.count(chr(10)) + 1} lines")


if __name__ == "__main__":
    main(sys.argv[1])
