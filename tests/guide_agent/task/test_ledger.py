"""The exactly-once result ledger alone (no Zenoh): each accepted request gets one TaskResult,
a second one or one for a request never accepted is refused and logged."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from guide_agent.task.ledger import RESTARTED, LedgerError, ResultLedger
from guide_msgs.messages import GuidanceRequest, TaskResult


class Outbox:
    """What the ledger sent, in order: ('sorry', result) before an apology's result."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, TaskResult]] = []

    def send(self, result: TaskResult) -> None:
        self.sent.append(("result", result))

    def apologize(self, result: TaskResult) -> None:
        self.sent.append(("sorry", result))

    def results(self) -> list[TaskResult]:
        return [r for kind, r in self.sent if kind == "result"]


@pytest.fixture
def outbox() -> Outbox:
    return Outbox()


@pytest.fixture
def ledger(outbox: Outbox) -> ResultLedger:
    return ResultLedger(send=outbox.send, apologize=outbox.apologize)


def _request(request_id: str) -> GuidanceRequest:
    return GuidanceRequest(request_id=request_id, visitor_id="v1", destination="office")


def _result(request_id: str, outcome: str = "succeeded") -> TaskResult:
    return TaskResult.model_validate({"request_id": request_id, "outcome": outcome})


def test_an_accepted_request_gets_its_result(ledger: ResultLedger, outbox: Outbox) -> None:
    assert ledger.accept(_request("r1"))
    assert ledger.owes("r1")
    assert ledger.finish(_result("r1")) is True
    assert [r.request_id for r in outbox.results()] == ["r1"]
    assert [r.request_id for r in ledger.results] == ["r1"]
    assert not ledger.owes("r1")
    assert ledger.pending() == []


def test_a_result_for_an_unknown_request_is_refused_and_logged(
    ledger: ResultLedger, outbox: Outbox, caplog: pytest.LogCaptureFixture
) -> None:
    ledger.accept(_request("r1"))
    with caplog.at_level(logging.ERROR, logger="guide_agent.task.ledger"):
        assert ledger.finish(_result("nobody")) is False
    assert outbox.sent == []
    assert list(ledger.results) == []
    assert any("nobody" in r.getMessage() for r in caplog.records), caplog.text
    assert [r.request_id for r in ledger.pending()] == ["r1"]  # the known one still owed


def test_a_second_result_for_one_request_is_refused_and_logged(
    ledger: ResultLedger, outbox: Outbox, caplog: pytest.LogCaptureFixture
) -> None:
    ledger.accept(_request("r1"))
    assert ledger.finish(_result("r1", "succeeded")) is True
    with caplog.at_level(logging.ERROR, logger="guide_agent.task.ledger"):
        assert ledger.finish(_result("r1", "failed")) is False
    assert [(r.request_id, r.outcome) for r in outbox.results()] == [("r1", "succeeded")]
    assert [r.outcome for r in ledger.results] == ["succeeded"]
    assert "second result for r1 dropped" in caplog.text


def test_a_rejection_is_the_requests_one_result(
    ledger: ResultLedger, outbox: Outbox, caplog: pytest.LogCaptureFixture
) -> None:
    ledger.accept(_request("r1"))
    assert ledger.reject(_request("r1"), "busy: 8 request(s) already waiting") is True
    assert [(kind, r.request_id, r.outcome) for kind, r in outbox.sent] == [
        ("sorry", "r1", "rejected"),  # the apology goes out before the result
        ("result", "r1", "rejected"),
    ]
    assert outbox.results()[0].reason == "busy: 8 request(s) already waiting"
    assert not ledger.owes("r1")
    with caplog.at_level(logging.ERROR, logger="guide_agent.task.ledger"):
        assert ledger.finish(_result("r1")) is False
        assert ledger.reject(_request("r1"), "again") is False
    assert len(outbox.sent) == 2  # neither a result nor an apology after the rejection
    assert "second result for r1 dropped" in caplog.text


def test_apologize_only_when_asked(ledger: ResultLedger, outbox: Outbox) -> None:
    ledger.accept(_request("r1"))
    ledger.accept(_request("r2"))
    ledger.finish(_result("r1"))
    ledger.finish(
        TaskResult(request_id="r2", outcome="failed", reason="the agent stopped"), apologize=True
    )
    assert [(kind, r.request_id) for kind, r in outbox.sent] == [
        ("result", "r1"),
        ("sorry", "r2"),
        ("result", "r2"),
    ]


def test_pending_lists_the_requests_still_owed_oldest_first(ledger: ResultLedger) -> None:
    for request_id in ("r1", "r2", "r3", "r4"):
        ledger.accept(_request(request_id))
    ledger.finish(_result("r2"))
    ledger.reject(_request("r4"), "the agent stopped")
    assert [r.request_id for r in ledger.pending()] == ["r1", "r3"]
    assert ledger.owes("r1") and ledger.owes("r3")
    assert not ledger.owes("r2") and not ledger.owes("r4")


def test_a_request_id_seen_twice_is_one_request(ledger: ResultLedger, outbox: Outbox) -> None:
    assert ledger.accept(_request("r1")) is True
    assert ledger.accept(_request("r1")) is False  # still owed: the same request
    assert ledger.finish(_result("r1")) is True
    assert ledger.accept(_request("r1")) is False  # answered: still the same request
    assert ledger.finish(_result("r1")) is False
    assert [r.request_id for r in outbox.results()] == ["r1"]
    assert ledger.pending() == []


def test_results_survive_a_restart(tmp_path: Path, outbox: Outbox) -> None:
    """The agent dies mid-task: a new ledger on the same file answers what was owed, failed,
    and still knows every request_id (a replayed request is not served twice)."""
    path = tmp_path / "state" / "ledger.sqlite"
    first = ResultLedger(send=outbox.send, apologize=outbox.apologize, path=path)
    assert first.accept(_request("done"))
    assert first.finish(_result("done"))
    assert first.accept(_request("in-progress"))
    assert first.accept(_request("queued"))
    del first  # killed: nothing closes it (autocommit: every write is already on disk)
    after = Outbox()
    second = ResultLedger(send=after.send, apologize=after.apologize, path=path)
    assert [r.request_id for r in second.pending()] == ["in-progress", "queued"]
    assert second.recover() == 2
    assert [(r.request_id, r.outcome, r.reason) for r in after.results()] == [
        ("in-progress", "failed", RESTARTED),
        ("queued", "failed", RESTARTED),
    ]
    assert [kind for kind, _ in after.sent] == ["sorry", "result", "sorry", "result"]
    for request_id in ("done", "in-progress", "queued"):
        assert second.accept(_request(request_id)) is False
    assert second.recover() == 0
    second.close()


def _garbage(path: Path) -> bytes:
    data = b"not a database at all" * 100
    path.write_bytes(data)
    return data


def _truncated(path: Path) -> bytes:
    """A real ledger with 200 requests, cut in half as a power cut might leave it."""
    ledger = ResultLedger(send=lambda r: None, apologize=lambda r: None, path=path)
    for i in range(200):
        ledger.accept(_request(f"r{i}-" + "x" * 100))
    ledger.close()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    for side in path.parent.glob(path.name + "-*"):
        side.unlink()
    return data[: len(data) // 2]


@pytest.mark.parametrize("damage", [_garbage, _truncated])
def test_a_damaged_ledger_is_moved_aside_and_a_new_one_started(
    tmp_path: Path, outbox: Outbox, caplog: pytest.LogCaptureFixture, damage: object
) -> None:
    path = tmp_path / "ledger.sqlite"
    damaged = damage(path)  # type: ignore[operator]
    with caplog.at_level(logging.ERROR, logger="guide_agent.task.ledger"):
        ledger = ResultLedger(send=outbox.send, apologize=outbox.apologize, path=path)
    [aside] = sorted(tmp_path.glob("ledger.sqlite.damaged-*"))
    assert aside.read_bytes() == damaged  # kept, as it was, for whoever looks into it
    [line] = [r.getMessage() for r in caplog.records]
    assert "damaged" in line and str(aside) in line and "\n" not in line
    assert ledger.accept(_request("r1")) and ledger.finish(_result("r1"))  # a working ledger
    ledger.close()
    again = ResultLedger(send=outbox.send, apologize=outbox.apologize, path=path)
    assert again.accept(_request("r1")) is False  # the new one kept what it was told
    again.close()


def test_a_ledger_from_a_newer_agent_is_refused_with_one_line(tmp_path: Path) -> None:
    import sqlite3

    from guide_agent.task.ledger import LEDGER_VERSION

    path = tmp_path / "ledger.sqlite"
    ResultLedger(send=lambda r: None, apologize=lambda r: None, path=path).close()
    with sqlite3.connect(path) as db:
        db.execute(f"PRAGMA user_version = {LEDGER_VERSION + 1}")
    with pytest.raises(LedgerError, match="newer agent") as info:
        ResultLedger(send=lambda r: None, apologize=lambda r: None, path=path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)
    assert sorted(tmp_path.glob("*damaged*")) == []  # refused, not moved aside


def test_a_ledger_that_cannot_be_written_fails_with_one_line(tmp_path: Path) -> None:
    path = tmp_path / "ledger.sqlite"
    path.mkdir()  # a folder where the file should be
    with pytest.raises(LedgerError, match="ledger.sqlite") as info:
        ResultLedger(send=lambda r: None, apologize=lambda r: None, path=path)
    assert "\n" not in str(info.value)


def test_old_finished_requests_are_forgotten_beyond_the_bound(outbox: Outbox) -> None:
    ledger = ResultLedger(
        send=outbox.send, apologize=outbox.apologize, finished_kept=10, results_kept=5
    )
    for i in range(30):
        assert ledger.accept(_request(f"r{i}"))
        assert ledger.finish(_result(f"r{i}"))
    assert ledger.accept(_request("r0")) is True  # forgotten long ago: a new request
    assert ledger.accept(_request("r29")) is False  # recent: remembered


def test_the_history_of_results_is_bounded(outbox: Outbox) -> None:
    ledger = ResultLedger(send=outbox.send, apologize=outbox.apologize, results_kept=3)
    for i in range(5):
        ledger.accept(_request(f"r{i}"))
        ledger.finish(_result(f"r{i}"))
    assert [r.request_id for r in ledger.results] == ["r2", "r3", "r4"]
    assert len(outbox.results()) == 5


def test_finished_requests_are_pruned_only_past_a_tenth_over_the_bound(outbox: Outbox) -> None:
    """finished_kept 10: the table may grow to 11 rows (10 x 1.1) before the oldest finished
    ones go, and then it keeps the 10 newest. Counted by hand: the 12th finish removes the
    rows of r0 and r1 (sequence numbers 1 and 2, at most 12 - 10)."""
    ledger = ResultLedger(send=outbox.send, apologize=outbox.apologize, finished_kept=10)
    for i in range(11):
        assert ledger.accept(_request(f"r{i}"))
        assert ledger.finish(_result(f"r{i}"))
    assert ledger.accept(_request("r0")) is False  # 11 rows: none forgotten yet
    assert ledger.accept(_request("r11"))
    assert ledger.finish(_result("r11"))
    assert ledger.accept(_request("r2")) is False  # the oldest kept
    assert ledger.accept(_request("r1")) is True  # forgotten: a new request now
    assert ledger.accept(_request("r0")) is True


def test_the_ledger_is_used_from_other_threads(outbox: Outbox) -> None:
    """The agent's tick thread accepts and finishes; stop() recovers from the main thread."""
    import threading

    ledger = ResultLedger(send=outbox.send, apologize=outbox.apologize)
    errors: list[BaseException] = []

    def serve() -> None:
        try:
            assert ledger.accept(_request("t1"))
            assert ledger.finish(_result("t1"))
            assert ledger.accept(_request("t2"))
        except BaseException as exc:  # noqa: BLE001 - reported below, in the test's thread
            errors.append(exc)

    worker = threading.Thread(target=serve)
    worker.start()
    worker.join()
    assert errors == []
    assert ledger.recover() == 1
    assert [(r.request_id, r.outcome) for r in outbox.results()] == [
        ("t1", "succeeded"),
        ("t2", "failed"),
    ]


def test_a_ledger_in_folders_that_do_not_exist_yet_makes_them(tmp_path: Path) -> None:
    path = tmp_path / "state" / "svp-guide" / "robots" / "ledger.sqlite"
    ledger = ResultLedger(send=lambda r: None, apologize=lambda r: None, path=path)
    assert ledger.accept(_request("first"))
    ledger.close()
    assert path.is_file()


def test_a_task_that_ends_without_its_result_still_gets_one(
    ledger: ResultLedger, outbox: Outbox
) -> None:
    """The intake tells the ledger which request is in service; when the next one is taken,
    or the task goes idle, one still owed its result ends failed: never none."""
    from guide_agent.task.ledger import NO_RESULT

    for rid in ("r1", "r2", "r3"):
        assert ledger.accept(_request(rid))
    ledger.serve("r1")
    assert ledger.report(_result("r1"))  # r1 told its own result
    ledger.serve("r2")  # r1 has it: nothing more for r1
    ledger.serve(None)  # r2's task ended saying nothing
    ledger.serve("r3")
    ledger.serve("r3")  # the same task again: nothing
    assert [(r.request_id, r.outcome, r.reason) for r in outbox.results()] == [
        ("r1", "succeeded", None),
        ("r2", "failed", NO_RESULT),
    ]
    assert ledger.owes("r3") and ledger.in_service == "r3"


def test_only_the_request_in_service_takes_the_task_s_result(
    ledger: ResultLedger, outbox: Outbox, caplog: pytest.LogCaptureFixture
) -> None:
    for rid in ("r1", "r2"):
        assert ledger.accept(_request(rid))
    ledger.serve("r1")
    with caplog.at_level(logging.ERROR, logger="guide_agent.task.ledger"):
        assert not ledger.report(_result("r2"))  # r2 waits in the queue: not the task's
        assert ledger.report(_result("r1"))
        assert not ledger.report(_result("r1", "failed"))  # a second result
    assert [r.request_id for r in outbox.results()] == ["r1"]
    assert ledger.owes("r2")
    assert any("not the request in service" in r.getMessage() for r in caplog.records)


def test_a_task_cut_short_ends_failed_with_an_apology_once(
    ledger: ResultLedger, outbox: Outbox
) -> None:
    assert ledger.accept(_request("r1"))
    assert not ledger.end_service("the agent stopped")  # nothing in service yet
    ledger.serve("r1")
    assert ledger.end_service("the agent stopped")
    assert not ledger.end_service("the agent stopped")
    assert [(kind, r.outcome, r.reason) for kind, r in outbox.sent] == [
        ("sorry", "failed", "the agent stopped"),
        ("result", "failed", "the agent stopped"),
    ]
    assert ledger.in_service is None


def test_a_full_disk_refuses_new_requests_and_loses_no_result_of_one_taken(
    tmp_path: Path, outbox: Outbox, caplog: pytest.LogCaptureFixture
) -> None:
    """The ledger on a real full disk (a small tmpfs, filled): a new request cannot be recorded,
    so it is refused at once with that reason (and a repeat of it gets nothing more); a request
    taken before still gets its result, sent though not recorded; once there is room again,
    that result is written, so the next start owes nothing."""
    from guide_agent.task.ledger import CANNOT_RECORD
    from tests.guide_agent.disks import fill, small_disk

    with small_disk(tmp_path / "disk", kib=256) as disk:
        path = disk / "ledger.sqlite"
        ledger = ResultLedger(send=outbox.send, apologize=outbox.apologize, path=path)
        assert ledger.accept(_request("before"))
        filler = fill(disk)
        with caplog.at_level(logging.WARNING, logger="guide_agent.task.ledger"):
            assert not ledger.accept(_request("while-full"))
            assert not ledger.accept(_request("while-full"))  # its repeat: no second answer
            assert ledger.finish(_result("before"))  # taken before: answered all the same
        refused = [r for r in outbox.results() if r.request_id == "while-full"]
        assert [(r.outcome, r.reason) for r in refused] == [("rejected", CANNOT_RECORD)]
        assert ("sorry", refused[0]) in outbox.sent  # the visitor hears why
        assert [r.outcome for r in outbox.results() if r.request_id == "before"] == ["succeeded"]
        assert not ledger.owes("before") and ledger.pending() == []
        cannot = [r for r in caplog.records if r.levelno == logging.ERROR]
        assert len(cannot) == 1, "one line for the spell, not one per write"
        # room again: the next request is taken, and the result sent meanwhile is recorded
        filler.unlink()
        assert ledger.accept(_request("after"))
        ledger.close()
        again = Outbox()
        restarted = ResultLedger(send=again.send, apologize=again.apologize, path=path)
        assert [r.request_id for r in restarted.pending()] == ["after"]
        assert restarted.recover() == 1 and [r.request_id for r in again.results()] == ["after"]
        restarted.close()
