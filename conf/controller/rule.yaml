# Charge-sustaining rule-based baseline (documented in README "Rule-based baseline").
# Every value is the RuleControllerConfig schema's default (hevems_cli.configs.simulate; docs/ARCHITECTURE.md, "Where defaults live").
