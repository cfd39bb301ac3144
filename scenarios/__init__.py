"""Built-in scenarios (one folder each: scenario.toml + mesh), resolved by svp.scenario."""
