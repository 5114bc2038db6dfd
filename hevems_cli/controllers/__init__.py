"""Controllers that are not learned: the rule-based baseline (`rule`) and adaptive ECMS (`ecms`).

Each is a factory returning `policy(k, soc) -> P_e` for `hevems_cli.model.api.rollout`:
`rule.rule_policy(cfg, steps, pe_max_w)`, `ecms.ecms_policy(cfg, pt, steps, problem)`
(docs/controllers.md)."""
