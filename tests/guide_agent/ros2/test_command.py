"""``guide-agent ros2`` without ROS 2 installed: one line that says how to install it."""

from __future__ import annotations

import sys

import pytest

from guide_agent.cli import main


def test_without_the_ros2_extra_the_command_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "rclpy", None)  # import rclpy now raises ImportError
    monkeypatch.delitem(sys.modules, "guide_agent.ros2.bridge", raising=False)
    assert main(["ros2", "lab"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "ROS 2 is not installed" in err[0] and "pip install -e '.[ros2]'" in err[0]


def test_a_bad_option_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ros2", "lab", "--rate-hz", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rate" in err[0]
