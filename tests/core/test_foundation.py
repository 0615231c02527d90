"""The foundation: error tree, machine profile, atomic writes, CLI error handling."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cellctl.errors import CellError, ConfigError, DeviceTimeout, LinkLost, DxfError
from cellctl.fsio import atomic_write, atomic_write_text
from cellctl.profile import load_profile, profile_from_dict


def test_error_tree_roots_and_builtins() -> None:
    assert issubclass(DeviceTimeout, CellError) and issubclass(DeviceTimeout, TimeoutError)
    assert issubclass(LinkLost, ConnectionError)
    assert issubclass(DxfError, ValueError)
    assert ConfigError("x").exit_code != 0


def test_default_profile_matches_grbl_factory_settings() -> None:
    p = load_profile()
    assert p.kinematics.max_rate == (500.0, 500.0, 500.0)  # $110-$112
    assert p.kinematics.acceleration == (10.0, 10.0, 10.0)  # $120-$122
    assert p.kinematics.junction_deviation == pytest.approx(0.010)  # $11
    assert p.envelope.x == (-200.0, 0.0)  # $130 in GRBL's negative machine space
    assert p.rx_buffer == 128


def test_profile_overlay_from_grbl_settings() -> None:
    p = load_profile().with_grbl_settings({110: 3000.0, 120: 1000.0, 130: 600.0, 11: 0.02})
    assert p.kinematics.max_rate[0] == 3000.0 and p.kinematics.acceleration[0] == 1000.0
    assert p.envelope.x == (-600.0, 0.0) and p.kinematics.junction_deviation == 0.02


def test_envelope_and_work_coordinates() -> None:
    p = load_profile()
    assert p.to_machine((10.0, 20.0, 0.0)) == (-190.0, -180.0, -10.0)
    assert p.envelope.contains(p.to_machine((10.0, 20.0, 0.0)))
    assert p.envelope.violations((5.0, -10.0, -250.0)) == ["X 5.000 > 0.000", "Z -250.000 < -200.000"]
    assert p.work_envelope().x == (0.0, 200.0)


@pytest.mark.parametrize(
    "data, fragment",
    [
        ({"cutter": {"mode": "waterjet"}}, "cutter.mode"),
        ({"envelope": {"x": [0, -5]}}, "min 0.0 must be below"),
        ({"bogus": {}}, "unknown section"),
        ({"cutter": {"colour": 1}}, "colour"),
        ({"kinematics": {"acceleration": [1, 2]}}, "list of 3"),
    ],
)
def test_bad_profiles_are_config_errors(data: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        profile_from_dict(data, "p.toml")


def test_atomic_write_keeps_old_file_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "out.nc"
    atomic_write_text(target, "old\n")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as fh:
            fh.write("half-written")
            raise RuntimeError("boom")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.nc"]


def test_cli_error_is_one_line_and_nonzero(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[machine\n")
    proc = subprocess.run([sys.executable, "-m", "cellctl.cli", "profile", "--machine", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "not valid TOML" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_lists_every_command_and_imports_only_the_one_asked_for() -> None:
    from cellctl.cli import build_parser, command_modules, requested_command

    assert requested_command(["-v", "--log-file", "x.log", "profile", "--machine", "m"]) == "profile"
    assert requested_command(["--help"]) is None
    assert {"profile", "sim"} <= set(command_modules())
    probe = ("import sys, cellctl.cli as c; c.build_parser('profile'); "
             "print(any(m in sys.modules for m in ('cv2', 'scipy', 'ezdxf', 'trimesh')))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
    help_text = build_parser().format_help()
    assert all(name in help_text for name in command_modules())


def test_atomic_write_gives_usual_permissions(tmp_path: Path) -> None:
    import os

    mask = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "job.nc", "G0 X0\n")
    finally:
        os.umask(mask)
    assert (tmp_path / "job.nc").stat().st_mode & 0o777 == 0o644
