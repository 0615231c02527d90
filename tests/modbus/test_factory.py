"""``open_backend``: the kind from the profile or the URL; options honoured where they apply (GRBL baud,
RX buffer, status timeout; Modbus RTU baud, status timeout, register map), refused with the reason
where they do not; the profile's [spindle] VFD gates a GRBL machine. Nothing is connected here."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from cellctl.errors import ConfigError
from cellctl.machine.factory import open_backend
from cellctl.machine.grbl import GrblMachine
from cellctl.machine.modbus import ModbusMachine
from cellctl.machine.spindle_gate import VfdGatedMachine
from cellctl.profile import load_profile

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "cellctl" / "profiles" / "modbus_table.toml"


def test_grbl_options_are_honoured() -> None:
    m = open_backend(load_profile(), url="/dev/ttyACM0", baud=250000, rx_size=1024, status_timeout=1.5)
    assert isinstance(m, GrblMachine) and m.kind == "grbl" and not m.resumes_itself
    assert (m.url, m.baud, m.rx_size, m.status_timeout) == ("/dev/ttyACM0", 250000, 1024, 1.5)
    d = open_backend(load_profile())                       # the profile's port and baud
    assert (d.url, d.baud, d.rx_size, d.status_timeout) == ("/tmp/cellctl-grbl", 115200, 128, 3.0)


def test_modbus_from_the_profile_or_the_url_with_rtu_baud_and_status_timeout() -> None:
    m = open_backend(load_profile(TABLE))
    assert isinstance(m, ModbusMachine) and m.kind == "modbus" and m.resumes_itself
    assert m.url == "tcp://127.0.0.1:5020" and m.link.retry_for == 10.0 and m.heartbeat_timeout == 3.0
    r = open_backend(load_profile(), url="rtu:///dev/ttyUSB3?baud=9600&id=4", baud=115200, status_timeout=2.0)
    assert isinstance(r, ModbusMachine)
    assert (r.link.spec.baud, r.link.spec.path, r.link.device_id) == (115200, "/dev/ttyUSB3", 4)
    assert r.link.retry_for == 2.0 and r.heartbeat_timeout == 2.0


@pytest.mark.parametrize("kw,words", [
    ({"url": "tcp://127.0.0.1:502", "rx_size": 1024}, "rx size does not apply to tcp://127.0.0.1:502"),
    ({"url": "tcp://127.0.0.1:502", "baud": 19200}, "baud does not apply to tcp://127.0.0.1:502: Modbus TCP"),
    ({"url": "/dev/ttyACM0", "regmap": "map.toml"}, "a register map (map.toml) is for a Modbus controller"),
    ({"url": "/dev/ttyACM0", "status_timeout": 0.0}, "status timeout must be positive"),
    ({"url": "tcp://nohost", "baud": -1}, "baud must be positive"),
])
def test_options_that_do_not_apply_are_refused_with_the_reason(kw: dict, words: str) -> None:
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        open_backend(load_profile(), **kw)


def test_a_modbus_profile_with_a_serial_port_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"/dev/ttyUSB0: not a Modbus link .* controller = \"modbus\""):
        open_backend(load_profile(TABLE), url="/dev/ttyUSB0")


def test_the_spindle_vfd_gates_grbl_and_is_refused_for_modbus() -> None:
    vfd = {"vfd": "rtu:///dev/ttyUSB1?baud=19200&id=2", "timeout": 5}
    g = open_backend(replace(load_profile(), spindle=vfd))
    assert isinstance(g, VfdGatedMachine) and isinstance(g.inner, GrblMachine)
    assert g.kind == "grbl" and g.url == "/tmp/cellctl-grbl" and g.spindle.config.timeout == 5.0
    with pytest.raises(ConfigError, match=r"\[spindle\] vfd gates a GRBL machine"):
        open_backend(replace(load_profile(TABLE), spindle=vfd))
