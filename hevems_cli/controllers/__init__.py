"""Controllers that are not learned: the rule-based baseline."""
