"""A burst of 100 guidance requests from four dialogue clients at once: every request gets
exactly one TaskResult with its own request_id, served in turn or rejected as busy by the
agent's documented policy (AgentConfig: ``queue_size`` wait beside the one in service)."""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterator
from functools import partial

import pytest
import zenoh

from guide_agent.net.transport import decode
from guide_msgs.keys import DIALOGUE, Keys
from guide_msgs.messages import GuidanceRequest, TaskResult, Utterance, VisitorAnswer
from tests.behaviours.scenes import BASE_XY
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.task.test_agent import System, agent_alive, near

CLIENTS = 4
PER_CLIENT = 25


@pytest.fixture(scope="module")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


@pytest.fixture(params=[None, 3], ids=["default-queue", "queue-of-3"])
def system(desk: Desk, request: pytest.FixtureRequest) -> Iterator[System]:
    """The agent with AgentConfig's documented queue, and with a queue of 3."""
    s = System(desk=desk) if request.param is None else System(desk=desk, queue_size=request.param)
    yield s
    s.close()


class Client:
    """A dialogue client: sends its requests as fast as it can and answers ``seen`` to every
    check_seen about one of them."""

    def __init__(self, *, session: zenoh.Session, keys: Keys, name: str) -> None:
        self.session = session
        self.keys = keys
        self.requests = [
            GuidanceRequest(request_id=f"{name}-{i:02d}", visitor_id="visitor", destination="hall")
            for i in range(PER_CLIENT)
        ]
        self._ids = {r.request_id for r in self.requests}
        self._pub = session.declare_publisher(
            keys.dialogue_request, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._answers = session.declare_publisher(keys.dialogue_answer)
        self._sub = session.declare_subscriber(keys.dialogue_say, self._on_say)
        self._token = session.liveliness().declare_token(keys.alive(DIALOGUE))

    def _on_say(self, sample: zenoh.Sample) -> None:
        u = decode(Utterance, sample.payload.to_bytes(), key="say")
        if u is not None and u.act == "check_seen" and u.request_id in self._ids:
            self._answers.put(VisitorAnswer(request_id=u.request_id, act="seen").to_bytes())

    def burst(self, go: threading.Event) -> None:
        go.wait()
        for request in self.requests:
            self._pub.put(request.to_bytes())

    def close(self) -> None:
        self._sub.undeclare()
        self._token.undeclare()


def test_burst_of_100_requests_each_gets_exactly_one_result_by_the_queue_policy(
    system: System,
) -> None:
    s = system
    queue_size = s.agent.config.queue_size
    clients = [Client(session=s.net.peer(), keys=s.keys, name=f"c{n}") for n in range(CLIENTS)]
    try:
        for c in clients:
            assert s._wait(partial(agent_alive, c.session, s.keys))
        go = threading.Event()
        threads = [threading.Thread(target=c.burst, args=(go,)) for c in clients]
        for t in threads:
            t.start()
        go.set()
        for t in threads:
            t.join(timeout=30.0)
        sent = [r.request_id for c in clients for r in c.requests]
        assert s.recorder.wait_for(lambda rec: len(rec.on("task/result")) >= len(sent), 60.0)
        results = [TaskResult.model_validate(r) for r in s.recorder.on("task/result")]
        assert Counter(r.request_id for r in results) == Counter(sent)  # one each, no stranger

        busy = [r for r in results if r.outcome == "rejected"]
        served = [r for r in results if r.outcome != "rejected"]
        assert all(r.reason is not None and r.reason.startswith("busy") for r in busy)
        assert all(r.outcome == "succeeded" for r in served)
        # the whole burst arrives while the first request is in service (a task takes seconds,
        # the burst milliseconds): exactly that one and a full queue of queue_size are served
        assert len(served) == queue_size + 1, (queue_size, [r.request_id for r in served])
        # FIFO intake: of each client's requests, the first ones are served and every one
        # after them is refused; nothing it sent later overtakes one refused before
        served_ids = {r.request_id for r in served}
        for c in clients:
            mine = [r.request_id for r in c.requests]
            n_served = sum(rid in served_ids for rid in mine)
            assert set(mine[:n_served]) <= served_ids, (c.requests[0].request_id, n_served)
            assert not set(mine[n_served:]) & served_ids
        # refused at once, not after waiting: every "busy" result was out before the first
        # served task ended
        first_done = min(results.index(r) for r in served)
        assert all(results.index(r) < first_done for r in busy)
        # every rejected visitor heard an apology naming the reason
        apologies = {
            u["request_id"] for u in s.recorder.on("dialogue/say") if u["act"] == "apologize"
        }
        assert {r.request_id for r in busy} <= apologies

        # served one at a time, each client's requests in the order it sent them
        phases = [(st["request_id"], st["phase"]) for st in s.recorder.on("task/status")]
        order = [rid for rid, phase in phases if phase == "received"]
        assert sorted(order) == sorted(r.request_id for r in served)
        for c in clients:
            mine = [rid for rid in order if rid.startswith(f"{c.requests[0].request_id[:3]}")]
            assert mine == sorted(mine)
        for first, second in zip(order, order[1:], strict=False):
            assert phases.index((first, "done")) < phases.index((second, "received"))
        assert near(s.robot_xy(), BASE_XY)
        assert s.agent._thread is not None and s.agent._thread.is_alive()
    finally:
        for c in clients:
            c.close()
