"""The simulated world the agent acts in: perception, navigation and gestures.

``motion`` moves bodies on the navigation grid, ``config`` says what a world is built from,
``world`` is the pure state machine (``SimWorld``: ``handle(msg)`` and ``step(dt_s)`` return
what to publish), ``node`` serves it over Zenoh (``World``) and ``command`` is
``guide-agent sim``; imports run in that order only.
"""
