"""The guide agent: a py-trees supervisor of the whole guiding task, talking over Zenoh."""
