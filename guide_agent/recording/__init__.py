"""Recording of each guiding task into an MCAP file (``guide-agent run --record DIR``) and its
replay as a timeline (``guide-agent replay FILE``).

``channels``: which channel and schema each recorded message gets; ``files``: the files' names
and how to find a task's; ``scene``: the building and the poses as Foxglove messages;
``recorder``: the Zenoh listener and writer; ``replay``: the command that reads a file back.
"""
