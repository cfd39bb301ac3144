"""The guide task's message models and Zenoh key names: a leaf that both the behaviours and the
agent import, and that imports nothing of theirs (only the planner's own models)."""
