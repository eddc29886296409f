"""The command line's errors: bad input is one line and status 2; a fault of the code keeps its traceback."""

import subprocess
import sys

import pytest

from stereohead.cli import main
from stereohead.errors import UserError


def test_bad_input_is_one_line_and_status_2(tmp_path, capsys):
    code = main(["rig", "make", str(tmp_path / "rig.json"), "--size", "640x480", "--focal", "500",
                 "--baseline", "-0.1"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.splitlines() == ["stereohead rig: error: baseline -0.1 m is outside [0.005, 2] m"]
    assert not (tmp_path / "rig.json").exists()


def test_a_value_error_of_the_code_is_not_taken_for_bad_input(tmp_path, monkeypatch):
    import stereohead.cli.camera as camera

    def broken(args) -> int:
        raise ValueError("a bug inside the command")

    # add_commands reads the module's function when the parser is built, inside main
    monkeypatch.setattr(camera, "_cmd_rig_make", broken)
    with pytest.raises(ValueError, match="a bug inside the command") as info:
        main(["rig", "make", str(tmp_path / "rig.json"), "--size", "640x480", "--focal", "500", "--baseline", "0.1"])
    assert not isinstance(info.value, UserError)


def test_a_fault_shows_its_traceback_and_no_status_2(tmp_path):
    code = f"""
import stereohead.cli.camera as camera

def broken(args):
    raise ValueError("a bug inside the command")

camera._cmd_rig_make = broken
from stereohead.cli import main
raise SystemExit(main(["rig", "make", {str(tmp_path / "rig.json")!r}, "--size", "64x48", "--focal", "50",
                       "--baseline", "0.1"]))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    assert "Traceback (most recent call last)" in out.stderr and "in broken" in out.stderr
    assert out.stderr.rstrip().endswith("ValueError: a bug inside the command")
