"""The planner served as the ``guide/{r}/svp/plan`` queryable: PlanRequest in, PlanResult out,
a one-line reply error on bad input, and the agent keeps serving."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
import zenoh

from guide_agent.task.agent import GuideAgent
from guide_agent.task.config import AgentConfig
from guide_msgs.keys import AGENT, Keys
from svp.models import PlanResult
from tests.behaviours.scenes import BASE_XY, VISITOR_XY
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.loopback import Net


@pytest.fixture(scope="module")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


@dataclass(kw_only=True)
class Served:
    agent: GuideAgent
    client: zenoh.Session
    keys: Keys

    def query(self, payload: bytes | None) -> tuple[str, object]:
        """('ok', PlanResult) or ('err', message) of the one reply."""
        replies = list(self.client.get(self.keys.svp_plan, payload=payload, timeout=10.0))
        assert len(replies) == 1, f"expected one reply, got {len(replies)}"
        reply = replies[0]
        if reply.ok is not None:
            return "ok", PlanResult.model_validate_json(reply.ok.payload.to_bytes())
        assert reply.err is not None
        return "err", reply.err.payload.to_bytes().decode()


@pytest.fixture
def served(desk: Desk) -> Iterator[Served]:
    net = Net()
    keys = Keys("querybot")
    agent = GuideAgent(
        scenario=desk.scenario,
        session=net.hub,
        keys=keys,
        planner=desk.planner,
        config=AgentConfig(),
    )
    agent.start()
    client = net.peer()
    give_up = time.monotonic() + 10.0
    while time.monotonic() < give_up:
        if any(r.ok is not None for r in client.liveliness().get(keys.alive(AGENT), timeout=1.0)):
            break
        time.sleep(0.02)
    try:
        yield Served(agent=agent, client=client, keys=keys)
    finally:
        agent.stop()
        net.close()


def _request(desk: Desk, destination: str = "office") -> dict[str, object]:
    req = desk.planner.request_for(destination, guide_xy=BASE_XY, visitor_xy=VISITOR_XY)
    return json.loads(req.model_dump_json())


def test_a_valid_request_gets_the_planners_result(served: Served, desk: Desk) -> None:
    body = _request(desk)
    kind, result = served.query(json.dumps(body).encode())
    assert kind == "ok" and isinstance(result, PlanResult)
    direct = desk.planner.plan(
        desk.planner.request_for("office", guide_xy=BASE_XY, visitor_xy=VISITOR_XY)
    )
    assert (result.status, result.landmark, result.guide, result.visitor) == (
        "ok",
        direct.landmark,
        direct.guide,
        direct.visitor,
    )


def test_minimal_request_of_interfaces_md_is_served(served: Served) -> None:
    minimal = {
        "guide": {"x": 1.5, "y": 2.0},
        "visitor": {"x": 2.25, "y": 2.0},
        "destination": {"x": 11.0, "y": 4.0},
        "landmarks": [{"name": "hall_sign"}],
    }
    kind, result = served.query(json.dumps(minimal).encode())
    assert kind == "ok" and isinstance(result, PlanResult) and result.landmark == "hall_sign"


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda b: b"{not json", "invalid PlanRequest: "),
        (
            lambda b: json.dumps({k: v for k, v in b.items() if k != "landmarks"}).encode(),
            "invalid PlanRequest: landmarks: Field required",
        ),
        (lambda b: json.dumps({**b, "guide": {"x": "left", "y": 0}}).encode(), "guide.x"),
        (lambda b: json.dumps(b).replace('"x": 1.5', '"x": NaN').encode(), "guide.x"),
        (lambda b: json.dumps({**b, "colour": "red"}).encode(), "colour"),
        (lambda b: json.dumps({**b, "landmarks": [{"name": "unicorn"}]}).encode(), "unicorn"),
        (lambda b: json.dumps({**b, "visitor": {"x": 500.0, "y": 2.0}}).encode(), "visitor"),
    ],
    ids=[
        "not-json",
        "missing-landmarks",
        "wrong-type",
        "nan",
        "unknown-field",
        "unknown-landmark",
        "off-the-map",
    ],
)
def test_bad_requests_get_a_one_line_error_naming_the_problem(
    served: Served, desk: Desk, mutate: object, expected: str
) -> None:
    payload = mutate(_request(desk))  # type: ignore[operator]
    kind, message = served.query(payload)
    assert kind == "err"
    assert isinstance(message, str) and expected in message and "\n" not in message


def test_empty_query_is_an_error_and_the_agent_still_serves(served: Served, desk: Desk) -> None:
    kind, message = served.query(None)
    assert kind == "err" and "payload must be a PlanRequest" in str(message)
    for _ in range(3):
        assert served.query(b"garbage")[0] == "err"
    kind, result = served.query(json.dumps(_request(desk, "hall")).encode())
    assert kind == "ok" and isinstance(result, PlanResult) and result.landmark == "hall_sign"
