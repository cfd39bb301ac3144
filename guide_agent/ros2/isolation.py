"""Running ROS 2 where its discovery cannot leave the machine: for tests and benchmarks."""

from __future__ import annotations

import os
import random
import shutil

_SETUP = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"


def loopback_argv(argv: list[str]) -> list[str]:
    """``argv`` run in a new network namespace with only loopback (as root: ``unshare -n``;
    otherwise in a user namespace too, ``unshare -rn``). ValueError when it cannot be made.

    Fast DDS discovers peers by multicast on every interface it finds. Inside a network namespace
    that holds only loopback (``unshare -n``), with loopback up, multicast on and a route for
    224.0.0.0/4, discovery takes under a second and loses nothing; without the route it takes
    seconds and loses the first samples.
    """
    unshare = shutil.which("unshare")
    ip = shutil.which("ip") or next(
        (p for p in ("/usr/sbin/ip", "/sbin/ip") if os.access(p, os.X_OK)), None
    )
    if unshare is None or ip is None:
        raise ValueError(
            "a loopback-only network namespace needs unshare and ip (util-linux, iproute2)"
        )
    flags = "-n" if os.geteuid() == 0 else "-rn"
    setup = _SETUP.replace("ip ", f"{ip} ")
    return [unshare, flags, "--", "sh", "-c", f'{setup} && exec "$@"', "sh", *argv]


def ros_env(base: dict[str, str] | None = None, *, domain_id: int | None = None) -> dict[str, str]:
    """The environment of a ROS 2 process that must stay on this machine, on its own domain.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is set as well (beside the namespace of
    :func:`loopback_argv`), and each run gets its own ``ROS_DOMAIN_ID``.
    """
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(random.randint(1, 101) if domain_id is None else domain_id)
    return env
