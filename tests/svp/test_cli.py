"""The ``svp`` command line: precompute, plan (file, stdin, convenience form), schema, render,
and one line with exit status 2 for every kind of bad input."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from svp.cli import main
from svp.models import PlanResult
from tests.svp.scenes import box, floor_box, make_scene, sign


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_scene(
        tmp_path_factory.mktemp("cli"),
        boxes=[
            floor_box(0, 0, 10, 6),
            box("Wall", (4.95, 0, 0), (5.05, 4.0, 2.5)),
            sign("SignB", center=(9.5, 2.0, 2.0), size=(0.05, 1.2, 0.8)),
        ],
        landmarks={"sign_b": ["SignB"]},
        destinations=[
            {
                "name": "shop_b",
                "position": [9.5, 1.0],
                "routes": [{"landmark": "sign_b", "route_duration_s": 5.0}],
            }
        ],
    )


@pytest.fixture(scope="module")
def cache(scene: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The scene's grids, precomputed once through the command (one worker: tests stay light)."""
    cache_dir = tmp_path_factory.mktemp("cli_cache")
    assert main(["precompute", str(scene), "--cache-dir", str(cache_dir), "--workers", "1"]) == 0
    return cache_dir


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def request_json(**overrides: object) -> dict[str, object]:
    req: dict[str, object] = {
        "guide": {"x": 2.0, "y": 2.0},
        "visitor": {"x": 2.5, "y": 2.6},
        "destination": {"x": 9.5, "y": 1.0},
        "landmarks": [{"name": "sign_b", "route_duration_s": 5.0}],
        "guide_model": {"max_range_m": 8.0},
    }
    req.update(overrides)
    return req


def test_precompute_says_where_the_cache_is(
    scene: Path, cache: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = run(["precompute", str(scene), "--cache-dir", str(cache)], capsys)
    assert code == 0
    assert "test_scene: grids at 0.4 m" in out
    grids_line, graph_line = out.strip().splitlines()[-2:]
    cache_file = Path(grids_line.rsplit("cache: ", 1)[1])
    assert cache_file.is_file() and cache_file.parent == cache
    # the route model is built and timed too
    assert graph_line.startswith("test_scene: route graph of ") and graph_line.endswith(" ms")


def test_plan_from_a_request_file(
    scene: Path, cache: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "req.json"
    f.write_text(json.dumps(request_json()))
    code, out, err = run(
        ["plan", str(scene), "--request", str(f), "--cache-dir", str(cache)], capsys
    )
    assert code == 0, err
    result = PlanResult.model_validate_json(out)
    assert result.status == "ok" and result.landmark == "sign_b"
    assert result.guide is not None and result.guide.y > 4.0  # to the end of the wall
    assert result.search == "exhaustive"


def test_plan_from_stdin_and_the_convenience_form_agree(
    scene: Path, cache: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sys, "stdin", io.StringIO(json.dumps(request_json())))
    code, out, _ = run(["plan", str(scene), "--request", "-", "--cache-dir", str(cache)], capsys)
    assert code == 0
    from_stdin = PlanResult.model_validate_json(out)
    argv = ["plan", str(scene), "--destination", "shop_b", "--guide", "2", "2"]
    argv += ["--visitor", "2.5", "2.6", "--max-range-m", "8", "--cache-dir", str(cache)]
    code, out, _ = run(argv, capsys)
    assert code == 0
    convenient = PlanResult.model_validate_json(out)
    assert convenient.guide == from_stdin.guide and convenient.visitor == from_stdin.visitor


def test_schema_prints_both_schemas(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["schema"], capsys)
    assert code == 0
    schemas = json.loads(out)
    assert set(schemas) == {"PlanRequest", "PlanResult"}
    assert "guide" in schemas["PlanRequest"]["properties"]
    assert "states_explored" in schemas["PlanResult"]["properties"]


@pytest.mark.parametrize(
    ("make_argv", "needle"),
    [
        (lambda s, c, f: ["plan", "no_such_scenario", "--request", f], "unknown scenario"),
        (lambda s, c, f: ["plan", s, "--request", f + ".missing"], "cannot read request"),
        (lambda s, c, f: ["plan", s, "--destination", "nowhere", "--guide", "2", "2",
                          "--visitor", "3", "2"], "unknown destination 'nowhere'"),
        (lambda s, c, f: ["plan", s], "give --request FILE"),
        (lambda s, c, f: ["plan", s, "--guide", "x", "2"], "invalid float value"),
        (lambda s, c, f: ["precompute", s, "--backend", "magic"], "invalid choice"),
        (lambda s, c, f: ["nonsense"], "invalid choice"),
    ],
)  # fmt: skip
def test_bad_arguments_give_one_line_and_status_2(
    scene: Path,
    cache: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    make_argv: object,
    needle: str,
) -> None:
    f = tmp_path / "req.json"
    f.write_text(json.dumps(request_json()))
    argv = make_argv(str(scene), str(cache), str(f))  # type: ignore[operator]
    code, out, err = run(
        [*argv, "--cache-dir", str(cache)] if argv[0] != "nonsense" else argv, capsys
    )
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("payload", "needle"),
    [
        ("{not json", "request"),
        (json.dumps(request_json(guide={"x": 2.0})), "guide.y: Field required"),
        (json.dumps(request_json(landmarks=[{"name": "nope"}])), "unknown landmark 'nope'"),
        (json.dumps(request_json(guide={"x": 99.0, "y": 2.0})), "guide position"),
        (json.dumps(request_json(params={"k_a1": 1, "k_a2": 1, "k_a3": 1})), "must not all"),
        (json.dumps(request_json(visitor_model={"speed_mps": -1})), "speed_mps"),
    ],
)
def test_bad_requests_give_one_line_and_status_2(
    scene: Path,
    cache: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    payload: str,
    needle: str,
) -> None:
    f = tmp_path / "bad.json"
    f.write_text(payload)
    code, out, err = run(
        ["plan", str(scene), "--request", str(f), "--cache-dir", str(cache)], capsys
    )
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err


def test_render_without_pictures_is_one_line(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "svp.pictures", None)  # import fails
    code, _, err = run(["render", "anything"], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "svp.pictures" in err


def test_the_console_entry_point_runs_without_traceback(tmp_path: Path) -> None:
    ok = subprocess.run(
        [sys.executable, "-m", "svp.cli", "schema"], capture_output=True, text=True, timeout=60
    )
    assert ok.returncode == 0 and "PlanRequest" in ok.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "svp.cli", "plan", str(tmp_path / "nowhere"), "--request", "-"],
        capture_output=True,
        text=True,
        input="{}",
        timeout=60,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
