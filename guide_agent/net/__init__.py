"""Zenoh plumbing: sessions, reliable delivery, the bus the agent talks through, peers."""
