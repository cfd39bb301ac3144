"""Recording of each guiding task into an MCAP file (``guide-agent run --record DIR``) and its
replay (``guide-agent replay FILE``): ``channels`` (channels, schemas), ``files`` (names, finding
a task's), ``scene`` (Foxglove messages), ``recorder`` (listener, writer), ``replay`` (reader).
"""
