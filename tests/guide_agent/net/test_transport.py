"""Sessions as the commands open them (guide_agent/net/transport.py), read from outside: what
the kernel says a process mapped, in a fresh interpreter so no other test's session counts."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

#: Two sessions on loopback, a reliable publisher and subscriber, 20 payloads of 20 kB (over
#: Zenoh's 3 kB threshold for implicit shared memory); prints what arrived and what was mapped.
EXCHANGE = textwrap.dedent(
    """
    import json, sys, threading, time
    from guide_agent.net.delivery import reliable_publisher, reliable_subscriber
    from guide_agent.net.transport import ZenohOptions, free_port, open_session

    extra = json.loads(sys.argv[1])
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    a = open_session(ZenohOptions(listen=(endpoint,), extra=extra))
    b = open_session(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(endpoint,), extra=extra))
    got, done = [], threading.Event()

    def on_sample(sample):
        got.append(sample.payload.to_bytes())
        if len(got) == 20:
            done.set()

    sub = reliable_subscriber(b, "guide/shm/test", on_sample)
    pub = reliable_publisher(a, "guide/shm/test")
    time.sleep(0.5)
    payloads = [bytes([i]) * 20_000 for i in range(20)]
    for p in payloads:
        pub.put(p)
    done.wait(10.0)
    maps = open("/proc/self/maps").read().splitlines()
    shm = sorted({line.split()[-1] for line in maps if "/dev/shm/" in line and "zenoh" in line})
    print(json.dumps({"intact": got == payloads, "shm": shm}))
    sub.undeclare(); pub.undeclare(); b.close(); a.close()
    """
)


def exchange(extra: dict[str, object]) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", EXCHANGE, json.dumps(extra)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_sessions_send_large_messages_without_shared_memory() -> None:
    """Zenoh puts messages over 3 kB into shared memory between local peers unless told not
    to; ours never do (a buffer not mapped within 100 ms under load was dropped, and a dead
    peer's 16 MB pool stayed mapped). The control run, shared memory switched back on, shows
    the kernel's map does see it when it is used, so the check can fail."""
    ours = exchange({})
    assert ours == {"intact": True, "shm": []}
    control = exchange({"transport/shared_memory/enabled": True})
    assert control["intact"] is True
    assert control["shm"], "with shared memory on, the sessions should have mapped a pool"
