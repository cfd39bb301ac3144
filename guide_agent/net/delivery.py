"""Delivery that survives a link drop: zenoh-ext's AdvancedPublisher and AdvancedSubscriber."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh
import zenoh.ext as zx

#: Samples each publisher keeps per key for late or recovering subscribers.
CACHE_SAMPLES = 256
#: Period of the sequence-number heartbeat that lets a subscriber see it missed the last sample.
HEARTBEAT_S = 0.5
#: Samples a subscriber asks each newly found publisher for.
HISTORY_SAMPLES = 256


@dataclass(frozen=True, kw_only=True)
class DeliveryConfig:
    """How much is kept and how fast misses are seen (defaults above, documented in
    docs/RELIABILITY.md). ``history``: a subscriber asks the publishers it finds for what they
    published before it came (off for a listener that must only react to what happens from now
    on, e.g. the simulated world; missed samples are still recovered). There is no age limit
    on history: peers do not timestamp their samples, so zenoh-ext could not apply one.

    On Wi-Fi, through a router, a link drops for seconds and a plain publication made meanwhile is
    lost for good (docs/sources.md). The keys whose every sample matters (docs/interfaces.md,
    "Delivery") go out through an AdvancedPublisher that keeps a cache of its latest samples, sends
    a heartbeat so subscribers can see they missed the last one, and announces itself (publisher
    detection); they are read through an AdvancedSubscriber that asks late-found publishers for
    their history and recovers missed samples from their caches. A subscriber gets each sample once:
    the extension tracks each publisher's sequence numbers.

    What it does not do: dedupe across a publisher's restart (a restarted process is a new
    publisher; its cache starts empty) — the agent's ledger dedupes requests by request_id.
    """

    cache_samples: int = CACHE_SAMPLES
    heartbeat_s: float = HEARTBEAT_S
    history: bool = True
    history_samples: int = HISTORY_SAMPLES


#: Live samples and recovery of missed ones, no history from before the subscription.
LIVE_ONLY = DeliveryConfig(history=False)


DEFAULT_DELIVERY = DeliveryConfig()


def reliable_publisher(
    session: zenoh.Session, key: str, *, config: DeliveryConfig = DEFAULT_DELIVERY
) -> zx.AdvancedPublisher:
    """A publisher whose samples a subscriber gets even across a short link drop (JSON, and
    held back rather than dropped when the link is congested)."""
    return zx.declare_advanced_publisher(
        session,
        key,
        encoding=zenoh.Encoding.APPLICATION_JSON,
        congestion_control=zenoh.CongestionControl.BLOCK,
        cache=zx.CacheConfig(
            config.cache_samples,
            replies_config=zx.RepliesConfig(congestion_control=zenoh.CongestionControl.BLOCK),
        ),
        sample_miss_detection=zx.MissDetectionConfig(
            heartbeat=config.heartbeat_s, sporadic_heartbeat=None
        ),
        publisher_detection=True,
    )


def _history(config: DeliveryConfig) -> zx.HistoryConfig | None:
    if not config.history:
        return None
    return zx.HistoryConfig(detect_late_publishers=True, max_samples=config.history_samples)


def reliable_subscriber(
    session: zenoh.Session,
    key: str,
    handler: Callable[[zenoh.Sample], Any] | Any,
    *,
    config: DeliveryConfig = DEFAULT_DELIVERY,
) -> zx.AdvancedSubscriber[Any]:
    """A subscriber that gets the history of publishers it finds late and recovers what it
    missed; ``handler`` is a callback or a zenoh handler (e.g. ``FifoChannel``)."""
    return zx.declare_advanced_subscriber(
        session,
        key,
        handler,
        history=_history(config),
        recovery=zx.RecoveryConfig(periodic_queries=None, heartbeat=True),
        subscriber_detection=True,
    )
