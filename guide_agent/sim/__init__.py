"""The simulated world the agent acts in: perception, navigation and gestures. Imports run in this
order only: ``motion`` (bodies on the grid), ``config`` (what a world is built from), ``world``
(pure ``SimWorld``), ``node`` (``World``, over Zenoh), ``command`` (``guide-agent sim``).
"""
