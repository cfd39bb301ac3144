"""Exactly-once task results that survive a restart: every GuidanceRequest the agent accepts gets
one TaskResult, a request_id seen twice is one request, and no result goes out for a request
that was never accepted or already has its result (docs/interfaces.md).
"""

from __future__ import annotations

import logging
import sqlite3
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from pathlib import Path

from guide_msgs.messages import GuidanceRequest, TaskResult

log = logging.getLogger(__name__)

#: Why a request still owed when the agent starts again ends.
RESTARTED = "the robot restarted"
#: Finished requests remembered (for deduplication) once the ledger grows past this.
FINISHED_KEPT = 100_000
#: The ledger file's layout (sqlite ``user_version``); a file from a newer one is refused.
LEDGER_VERSION = 1
#: Why a task that ended without a result (a bug in the tree) ends.
NO_RESULT = "internal error: the task ended without a result"
#: Why a request is refused while the ledger cannot be written (a full disk).
CANNOT_RECORD = (
    "the robot cannot keep track of requests just now (it cannot write its records): "
    "please ask again in a moment"
)
#: Request ids refused that way, remembered so a repeat gets no second answer.
REFUSED_KEPT = 10_000

_SCHEMA = """
CREATE TABLE IF NOT EXISTS requests (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    request_id TEXT NOT NULL UNIQUE,
    request TEXT NOT NULL,
    accepted_at REAL NOT NULL,
    result TEXT,
    finished_at REAL
);
CREATE INDEX IF NOT EXISTS owed ON requests (finished_at) WHERE finished_at IS NULL;
"""


class LedgerError(RuntimeError):
    """The ledger file cannot be opened or is not a ledger (the message names the file)."""


#: Latest results kept in memory for in-process readers (tests, the demo): filled in minutes,
#: so a long run's memory levels off soon (the ledger file keeps ``finished_kept``).
RESULTS_KEPT = 100


class ResultLedger:
    """The requests owed a TaskResult, in the order accepted, and the results sent.

    ``send`` publishes a result; ``apologize`` tells the visitor why their request ends
    (``result.reason``) and is called just before ``send`` when asked for. ``path``: the
    sqlite file that keeps the ledger across restarts (None: in memory, for tests and
    throwaway agents).

    The ledger alone decides whether a result may go out, and sends it. It also knows which request
    the task serves (:meth:`ResultLedger.serve`, told by the intake when the tree takes one), so a
    task that ends without its result, or is cut short, still gets one. With a ``path``
    it is a small sqlite database (the standard library's) that the agent writes before it acts:
    a request is recorded when accepted, its result when sent. An agent that dies mid-task and is
    started again with the same file answers every request it still owed ``failed``, "the robot
    restarted" (:meth:`ResultLedger.recover`), and knows every request_id it has seen, so a
    request replayed from a dialogue's cache is not served twice.

    Crash window: a result is sent, then recorded. A crash between the two (microseconds) gives
    that request a second result ("the robot restarted") after the restart; recording first would
    instead lose the result for good, which is worse for a visitor.
    """

    def __init__(
        self,
        *,
        send: Callable[[TaskResult], None],
        apologize: Callable[[TaskResult], None],
        path: Path | None = None,
        results_kept: int = RESULTS_KEPT,
        finished_kept: int = FINISHED_KEPT,
    ) -> None:
        self._send = send
        self._apologize = apologize
        self.path = path
        self._finished_kept = finished_kept
        self._lock = threading.Lock()
        try:
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self._db = _open(path)
            except sqlite3.OperationalError:  # cannot open or write it: not its content's fault
                raise
            except sqlite3.DatabaseError as exc:  # not a database, or a damaged one
                if path is None or not path.is_file():
                    raise
                aside = _move_aside(path)
                log.error(
                    "the result ledger %s is damaged (%s): moved to %s, starting a new one; "
                    "requests it owed a result are not known any more",
                    path,
                    exc,
                    aside,
                )
                self._db = _open(path)
        except (sqlite3.Error, OSError) as exc:
            raise LedgerError(f"cannot use the result ledger {path}: {exc}") from exc
        #: the latest results sent (bounded: the agent runs for days)
        self.results: deque[TaskResult] = deque(maxlen=results_kept)
        #: results sent whose record the disk refused (request_id -> (result, when)), written
        #: at the next write that succeeds
        self._unrecorded: dict[str, tuple[str, float]] = {}
        self._refused: OrderedDict[str, None] = OrderedDict()
        self._failing = False  # a write failed and was logged: the next ones are not
        self._in_service: str | None = None

    def close(self) -> None:
        with self._lock:
            self._db.close()

    # --- requests ----------------------------------------------------------------------------

    def accept(self, request: GuidanceRequest) -> bool:
        """Owe ``request`` one TaskResult, recorded before anything is done for it. False
        (logged) when its request_id is known already, owed or answered: one request, one
        result; the caller drops it."""
        with self._lock:
            if request.request_id in self._refused or request.request_id in self._unrecorded:
                known = True
            else:
                try:
                    self._flush_unrecorded()
                    self._db.execute(
                        "INSERT INTO requests (request_id, request, accepted_at) VALUES (?, ?, ?)",
                        (request.request_id, request.model_dump_json(), time.time()),
                    )
                except sqlite3.IntegrityError:
                    known = True
                except sqlite3.OperationalError as exc:  # a full disk, a read-only file
                    self._write_failed(exc)
                    self._refuse(request)
                    return False
                else:
                    known = False
                    self._write_succeeded()
        if known:
            log.info("request %s seen again: one request, one result", request.request_id)
        return not known

    def _refuse(self, request: GuidanceRequest) -> None:
        """Answer a request the ledger cannot record ``rejected`` at once (caller holds _lock):
        a request it took must never be lost, so it takes none it cannot keep."""
        self._refused[request.request_id] = None
        while len(self._refused) > REFUSED_KEPT:
            self._refused.popitem(last=False)
        result = TaskResult(request_id=request.request_id, outcome="rejected", reason=CANNOT_RECORD)
        log.warning("refused %s: the ledger cannot be written", request.request_id)
        self._apologize(result)
        self._send(result)
        self.results.append(result)

    def _write_failed(self, exc: sqlite3.Error) -> None:
        if not self._failing:
            log.error(
                "the result ledger %s cannot be written (%s): new requests are refused, "
                "results still go out, until it can",
                self.path,
                exc,
            )
        self._failing = True

    def _write_succeeded(self) -> None:
        if self._failing:
            log.warning("the result ledger %s can be written again", self.path)
        self._failing = False

    def _flush_unrecorded(self) -> None:
        """Write the results sent while the disk refused them (caller holds _lock; raises
        sqlite3.OperationalError while it still refuses)."""
        while self._unrecorded:
            request_id, (result, at) = next(iter(self._unrecorded.items()))
            self._db.execute(
                "UPDATE requests SET result = ?, finished_at = ? WHERE request_id = ?",
                (result, at, request_id),
            )
            del self._unrecorded[request_id]

    def owes(self, request_id: str) -> bool:
        """Whether a request with this id is still owed its result."""
        with self._lock:
            if request_id in self._unrecorded:
                return False
            row = self._db.execute(
                "SELECT 1 FROM requests WHERE request_id = ? AND finished_at IS NULL",
                (request_id,),
            ).fetchone()
        return row is not None

    def pending(self) -> list[GuidanceRequest]:
        """The requests still owed a result, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT request_id, request FROM requests WHERE finished_at IS NULL ORDER BY seq"
            ).fetchall()
            unrecorded = set(self._unrecorded)
        return [GuidanceRequest.model_validate_json(r[1]) for r in rows if r[0] not in unrecorded]

    # --- results -----------------------------------------------------------------------------

    def finish(self, result: TaskResult, *, apologize: bool = False) -> bool:
        """Send ``result`` (after an apology with its reason, when ``apologize``) if its request
        is owed one. False, logged and nothing sent, when it is not: a second result, or one for
        a request never accepted."""
        request_id = result.request_id
        with self._lock:
            row = self._db.execute(
                "SELECT finished_at FROM requests WHERE request_id = ?", (request_id,)
            ).fetchone()
            if request_id in self._unrecorded:
                row = (self._unrecorded[request_id][1],)
        if row is None or row[0] is not None:
            if row is not None:
                log.error("second result for %s dropped", request_id)
            else:
                log.error("result for %s dropped: no such request was accepted", request_id)
            return False
        if apologize:
            self._apologize(result)
        self._send(result)
        with self._lock:
            self._unrecorded[request_id] = (result.model_dump_json(), time.time())
            try:
                self._flush_unrecorded()
                self._prune()
            except sqlite3.OperationalError as exc:  # sent, kept here until it can be written
                self._write_failed(exc)
            else:
                self._write_succeeded()
        self.results.append(result)
        log.info(
            "result %s: %s%s",
            request_id,
            result.outcome,
            f" ({result.reason})" if result.reason else "",
        )
        return True

    # --- the request in service ---------------------------------------------------------

    @property
    def in_service(self) -> str | None:
        """The request_id of the request the task serves now (None: waiting for one)."""
        return self._in_service

    def serve(self, request_id: str | None) -> None:
        """The task now serves ``request_id`` (None: none). The one it served before, if it
        is still owed its result, ends ``failed``: a task that ends must have said how."""
        previous, self._in_service = self._in_service, request_id
        if previous is not None and previous != request_id and self.owes(previous):
            self.finish(TaskResult(request_id=previous, outcome="failed", reason=NO_RESULT))

    def report(self, result: TaskResult) -> bool:
        """The task's one result for the request in service (sent, as :meth:`finish`). False,
        logged and nothing sent, for a result of another request: a bug in the tree."""
        if result.request_id != self._in_service:
            log.error("result for %s dropped: it is not the request in service", result.request_id)
            return False
        return self.finish(result)

    def end_service(self, reason: str) -> bool:
        """Cut the task in service short: its request, if still owed, ends ``failed`` with
        ``reason``, the visitor hearing why; nothing is in service after. Returns whether a
        result went out."""
        request_id, self._in_service = self._in_service, None
        if request_id is None or not self.owes(request_id):
            return False
        result = TaskResult(request_id=request_id, outcome="failed", reason=reason)
        return self.finish(result, apologize=True)

    def reject(self, request: GuidanceRequest, reason: str) -> bool:
        """Answer an accepted request ``rejected`` with ``reason``, apologizing: its one result."""
        result = TaskResult(request_id=request.request_id, outcome="rejected", reason=reason)
        if not self.owes(request.request_id):
            return self.finish(result)  # refused and logged
        log.info("rejected %s: %s", request.request_id, reason)
        return self.finish(result, apologize=True)

    def recover(self) -> int:
        """Answer ``failed``, "the robot restarted", every request a previous run of the agent
        accepted and never answered (call once the result publisher is up). Returns how many."""
        owed = self.pending()
        for request in owed:
            log.warning("request %s was in progress when the agent stopped", request.request_id)
            self.finish(
                TaskResult(request_id=request.request_id, outcome="failed", reason=RESTARTED),
                apologize=True,
            )
        return len(owed)

    def _prune(self) -> None:
        """Forget the oldest finished requests beyond ``finished_kept`` (caller holds _lock)."""
        (count,) = self._db.execute("SELECT COUNT(*) FROM requests").fetchone()
        if count > self._finished_kept * 1.1:
            self._db.execute(
                "DELETE FROM requests WHERE finished_at IS NOT NULL AND seq <= "
                "(SELECT MAX(seq) FROM requests) - ?",
                (self._finished_kept,),
            )


def _open(path: Path | None) -> sqlite3.Connection:
    """The ledger's database, checked: sqlite.DatabaseError when the file is not a database or
    is damaged, LedgerError (one line) when a newer version of the agent wrote it."""
    db = sqlite3.connect(
        ":memory:" if path is None else str(path),
        check_same_thread=False,  # the tick thread and stop() use it, under _lock
        isolation_level=None,  # autocommit: each write is on disk when it returns
    )
    try:
        (check,) = db.execute("PRAGMA quick_check").fetchone()
        if check != "ok":
            raise sqlite3.DatabaseError(f"integrity check: {check}")
        (version,) = db.execute("PRAGMA user_version").fetchone()
        if version > LEDGER_VERSION:
            raise LedgerError(
                f"the result ledger {path} was written by a newer agent (layout {version}, "
                f"this one knows {LEDGER_VERSION}): use another --ledger, or a newer agent"
            )
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=FULL")
        db.executescript(_SCHEMA)
        db.execute(f"PRAGMA user_version = {LEDGER_VERSION}")
    except BaseException:
        db.close()
        raise
    return db


def _move_aside(path: Path) -> Path:
    """Rename a damaged ledger (and its write-ahead log) out of the way; the new name."""
    aside = path.with_name(f"{path.name}.damaged-{time.strftime('%Y%m%dT%H%M%S')}")
    n = 1
    while aside.exists():
        n += 1
        aside = path.with_name(f"{path.name}.damaged-{time.strftime('%Y%m%dT%H%M%S')}-{n}")
    path.rename(aside)
    for suffix in ("-wal", "-shm"):
        side = path.with_name(path.name + suffix)
        if side.exists():
            side.rename(aside.with_name(aside.name + suffix))
    return aside
