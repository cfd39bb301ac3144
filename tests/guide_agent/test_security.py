"""Keeping strangers off the robot's keys: everything lives under ``guide/{robot}/``, the agent
and its peers talk over TLS on loopback (certificates made here), and Zenoh's access control
with user/password authentication stops a stranger's GuidanceRequest before the agent sees it.
The configurations are those of docs/SECURITY.md."""

from __future__ import annotations

import datetime
import ipaddress
import json
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from guide_agent.dialogue.scripted import ScriptedDialogue, wait_for_token
from guide_agent.net.transport import ZenohOptions, free_port, open_session
from guide_agent.sim.config import WorldConfig
from guide_agent.sim.node import World
from guide_agent.task.agent import GuideAgent
from guide_agent.task.config import AgentConfig
from guide_msgs.keys import AGENT, Keys
from guide_msgs.messages import GuidanceRequest, VisitorAnswer
from svp.models import Point2
from tests.behaviours.scenes import VISITOR_XY
from tests.behaviours.support import Desk, shared_desk
from tests.guide_agent.loopback import Recorder
from tests.guide_agent.task.test_agent import TIME_SCALE, System, agent_alive


@pytest.fixture(scope="module")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


# --- one key prefix ---------------------------------------------------------------------------


def test_a_whole_task_stays_under_the_robots_own_key_prefix(desk: Desk) -> None:
    s = System(desk=desk)
    try:
        spy = s.net.peer()
        seen: list[str] = []
        lock = threading.Lock()

        def on_any(sample: zenoh.Sample) -> None:
            with lock:
                seen.append(str(sample.key_expr))

        sub = spy.declare_subscriber("**", on_any)
        # the spy's subscription must reach the peers before the task starts, or it misses the
        # first messages: the world's periodic states prove the routes are in place (the
        # dialogue's session is opened by serve(), so its first request may still be missed)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            with lock:
                if any(k.endswith("/nav/state") for k in seen):
                    break
            time.sleep(0.05)
        d = s.serve(["office"])  # guiding, pointing, route: every kind of message
        assert [r.outcome for r in d.results] == ["succeeded"]
        replies = list(spy.get(f"{s.keys.prefix}/svp/plan", payload=b"{}", timeout=5.0))
        assert len(replies) == 1 and replies[0].err is not None
        tokens = [str(r.ok.key_expr) for r in spy.liveliness().get("**", timeout=2.0) if r.ok]
        sub.undeclare()
        with lock:
            keys = set(seen)
        prefix = f"{s.keys.prefix}/"
        assert {"dialogue/say", "nav/goal", "task/result"} <= {k[len(prefix) :] for k in keys}
        assert all(k.startswith(prefix) for k in keys), sorted(k for k in keys if prefix not in k)
        assert sorted(tokens) == sorted(f"{prefix}alive/{c}" for c in ("agent", "dialogue", "sim"))
    finally:
        s.close()


# --- TLS -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Certificates:
    ca: Path
    server_cert: Path
    server_key: Path


def make_certificates(folder: Path) -> Certificates:
    """A self-signed CA and a server certificate it signs for 127.0.0.1 and localhost."""
    now = datetime.datetime.now(datetime.UTC)
    valid = {"not_valid_before": now - datetime.timedelta(minutes=5)}
    valid["not_valid_after"] = now + datetime.timedelta(days=1)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "guide robot test CA")])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(valid["not_valid_before"])
        .not_valid_after(valid["not_valid_after"])
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    key = ec.generate_private_key(ec.SECP256R1())
    names = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")]))
        .issuer_name(ca_name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(valid["not_valid_before"])
        .not_valid_after(valid["not_valid_after"])
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    out = Certificates(folder / "ca.pem", folder / "server.pem", folder / "server.key")
    out.ca.write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    out.server_cert.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    out.server_key.write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )
    return out


class Deployment:
    """Agent, sim, dialogues and recorder on sessions opened with given Zenoh settings (only
    the agent listens; everyone else connects to it), all closed at the end."""

    def __init__(self, *, desk: Desk, keys: Keys, agent_options: ZenohOptions) -> None:
        self.desk = desk
        self.keys = keys
        self.sessions: list[zenoh.Session] = []
        self.hub = self.open(agent_options)
        self.agent = GuideAgent(
            scenario=desk.scenario,
            session=self.hub,
            keys=keys,
            planner=desk.planner,
            config=AgentConfig(time_scale=TIME_SCALE, tick_period_s=0.02),
        )
        self.world: World | None = None
        self.recorder: Recorder | None = None
        self.dialogues: list[ScriptedDialogue] = []

    def open(self, options: ZenohOptions) -> zenoh.Session:
        session = open_session(options)
        self.sessions.append(session)
        return session

    def start(self, peer_options: ZenohOptions) -> None:
        self.recorder = Recorder(self.open(peer_options), self.keys)
        self.world = World(
            scenario=self.desk.scenario,
            session=self.open(peer_options),
            keys=self.keys,
            config=WorldConfig(
                time_scale=TIME_SCALE,
                visitor_start=Point2(x=VISITOR_XY[0], y=VISITOR_XY[1]),
                rate_hz=20.0,
            ),
            navgrid=self.desk.planner.grids().navgrid,
        )
        self.world.start()
        self.agent.start()
        assert System._wait(lambda: self.agent.bus.nav_state is not None), "no sim over the link"

    def ask(self, options: ZenohOptions, destination: str) -> ScriptedDialogue:
        dialogue = ScriptedDialogue(
            session=self.open(options), keys=self.keys, requests=[destination], answers=[]
        )
        self.dialogues.append(dialogue)
        dialogue.start()
        assert dialogue.finished(30.0), dialogue.error
        return dialogue

    def close(self) -> None:
        for d in self.dialogues:
            d.stop()
        self.agent.stop()
        if self.world is not None:
            self.world.stop()
        if self.recorder is not None:
            self.recorder.close()
        for session in reversed(self.sessions):
            try:
                session.close()
            except Exception:
                pass


def connecting(endpoint: str, **extra: Any) -> ZenohOptions:
    """A session that only connects (listening on nothing, not even the default)."""
    return ZenohOptions(listen=(), connect=(endpoint,), extra={"listen/endpoints": [], **extra})


@pytest.fixture
def deployments() -> Iterator[list[Deployment]]:
    made: list[Deployment] = []
    yield made
    for d in made:
        d.close()


def stranger_request(session: zenoh.Session, keys: Keys) -> GuidanceRequest:
    """A stranger asks for a known destination and answers on the robot's keys."""
    request = GuidanceRequest(request_id="stranger-1", visitor_id="visitor", destination="hall")
    session.put(keys.dialogue_request, request.to_bytes())
    answer = VisitorAnswer(request_id="stranger-1", act="seen")
    session.put(keys.dialogue_answer, answer.to_bytes())
    return request


def test_agent_and_peers_over_tls_on_loopback_serve_a_request(
    desk: Desk, tmp_path: Path, deployments: list[Deployment]
) -> None:
    certs = make_certificates(tmp_path)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    keys = Keys("tlsbot")
    server = ZenohOptions(
        listen=(endpoint,),
        extra={
            "transport/link/protocols": ["tls"],  # nothing in clear, not even if configured
            "transport/link/tls/listen_certificate": str(certs.server_cert),
            "transport/link/tls/listen_private_key": str(certs.server_key),
        },
    )
    trusted = connecting(endpoint, **{"transport/link/tls/root_ca_certificate": str(certs.ca)})
    dep = Deployment(desk=desk, keys=keys, agent_options=server)
    deployments.append(dep)
    dep.start(trusted)

    d = dep.ask(trusted, "hall")
    assert [r.outcome for r in d.results] == ["succeeded"]

    # no CA to check the server with, or plain TCP to the TLS port: no session with the agent
    for stranger_options in (
        connecting(endpoint),
        connecting(endpoint.replace("tls/", "tcp/")),
    ):
        stranger = dep.open(stranger_options)
        assert not wait_for_token(stranger, keys.alive(AGENT), timeout_s=1.0)
        stranger_request(stranger, keys)
    assert dep.agent.bus.requests is not None
    assert dep.agent.bus.requests.received == 1  # the trusted dialogue's only
    assert [r.request_id for r in dep.agent.results] == [d.results[0].request_id]


# --- access control --------------------------------------------------------------------------


def acl_settings(keys: Keys, dictionary: Path) -> dict[str, Any]:
    """User/password authentication of every peer, and guests kept off the robot's keys."""
    return {
        "transport/auth/usrpwd/dictionary_file": str(dictionary),
        "access_control": {
            "enabled": True,
            "default_permission": "allow",
            "rules": [
                {
                    "id": "robot keys read-only",
                    "permission": "deny",
                    "flows": ["ingress"],
                    "messages": [
                        "put",
                        "delete",
                        "query",
                        "declare_queryable",
                        "liveliness_token",
                    ],
                    "key_exprs": [f"{keys.prefix}/**"],
                }
            ],
            "subjects": [{"id": "guests", "usernames": ["guest"]}],
            "policies": [{"rules": ["robot keys read-only"], "subjects": ["guests"]}],
        },
    }


def test_access_control_keeps_a_strangers_request_from_the_agent(
    desk: Desk, tmp_path: Path, deployments: list[Deployment]
) -> None:
    dictionary = tmp_path / "users.txt"
    dictionary.write_text("robot:robot-secret\nguest:guest-secret\n")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = Keys("aclbot")
    server = ZenohOptions(listen=(endpoint,), extra=acl_settings(keys, dictionary))

    def as_user(user: str, password: str) -> ZenohOptions:
        return connecting(
            endpoint,
            **{"transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": password},
        )

    dep = Deployment(desk=desk, keys=keys, agent_options=server)
    deployments.append(dep)
    dep.start(as_user("robot", "robot-secret"))

    guest = dep.open(as_user("guest", "guest-secret"))
    assert wait_for_token(guest, keys.alive(AGENT), timeout_s=5.0)  # it may watch the robot
    stranger_request(guest, keys)
    # a valid request, which the robot's queryable would answer with a plan: the guest gets no
    # answer at all (an invalid one would get an error whether access control works or not)
    valid = json.dumps(
        {
            "guide": {"x": 1.5, "y": 2.0},
            "visitor": {"x": 2.25, "y": 2.0},
            "destination": {"x": 11.0, "y": 4.0},
            "landmarks": [{"name": "hall_sign", "route_duration_s": 0.0, "route_complexity": 0}],
        }
    ).encode()
    # the control first: the same query from the robot gets its plan in time, so the routes
    # are up and the queryable answers well within the wait the guest gets below
    robot = dep.open(as_user("robot", "robot-secret"))
    assert wait_for_token(robot, keys.alive(AGENT), timeout_s=5.0)
    asked_at = time.monotonic()
    answered = list(robot.get(keys.svp_plan, payload=valid, timeout=10.0))
    took_s = time.monotonic() - asked_at
    assert [r.ok is not None for r in answered] == [True], [
        r.err.payload.to_string() for r in answered if r.err is not None
    ]
    # the guest's query never reaches the queryable: no reply at all, not even an error, in
    # several times what the robot's took
    assert list(guest.get(keys.svp_plan, payload=valid, timeout=max(2.0, 5 * took_s))) == []
    nobody = dep.open(connecting(endpoint))  # no credentials: not even a session
    assert not wait_for_token(nobody, keys.alive(AGENT), timeout_s=1.0)
    stranger_request(nobody, keys)

    d = dep.ask(as_user("robot", "robot-secret"), "hall")  # after the strangers' attempts
    assert [r.outcome for r in d.results] == ["succeeded"]
    assert dep.agent.bus.requests is not None
    assert dep.agent.bus.requests.received == 1
    assert [r.request_id for r in dep.agent.results] == [d.results[0].request_id]
    assert dep.recorder is not None
    assert all(r["request_id"] != "stranger-1" for r in dep.recorder.on("task/result"))
    assert agent_alive(guest, keys)
