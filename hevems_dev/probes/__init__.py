"""The measurements behind claims in docs/ and BENCHMARKS.md that are not a `hev` command.

Run from a checkout: `python -m hevems_dev.probes.NAME ...` (each module's docstring gives its
arguments and the section it backs). Each uses only public API and config keys -- an extra `hev eval`
method is an entry of the documented registry `evaluation.baselines.BASELINES`, an agent variant is
a set of overrides -- so a refactor that breaks one breaks its test in tests/integration/lab/, not its evidence
silently. A probe that needed to patch private code left the repository with its claim
(docs/ARCHITECTURE.md, "Product and lab").

- `paper_variants`: agent variants under `experiment=paper`, counted by `hev bench convergence`'s rules;
- `eps_mixing`: one set of them (more epsilon-mixing of DP's actions);
- `signal_argmin`, `signal_shape`: the exact step optimum of a training signal, scored by `hev eval`;
- `regen_fraction`: the share of kinetic energy a stop returns to the battery;
- `startup_ab`: whole-process seconds of `hev dp cycle=udds` for several source trees, taking turns;
- `update_ab`: CPU microseconds per gradient update of each agent for several source trees, taking turns.
"""
