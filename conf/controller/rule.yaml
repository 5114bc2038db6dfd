# Charge-sustaining rule-based baseline (documented in README "Rule-based baseline").
name: rule
p_on_w: 5000.0
soc_low: 0.55
soc_target: 0.6
k_soc_w: 20000.0
