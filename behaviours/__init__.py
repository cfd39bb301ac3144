"""The leaves of the guide task's behaviour tree, reaching the world only through a port."""
