"""The guiding task: the agent, its behaviour tree, the result ledger and the plan service."""
