"""Protocol-level behaviour of the simulator over a real pty: banner, $ commands, status reports."""

from __future__ import annotations

import re
import time

import serial

STATUS_RE = re.compile(
    r"^<(Idle|Run|Hold:[01]|Jog|Alarm|Door:[0-3]|Check|Home|Sleep)"
    r"\|[MW]Pos:-?\d+\.\d{3},-?\d+\.\d{3},-?\d+\.\d{3}"
    r"(\|Bf:\d+,\d+)?(\|Ln:\d+)?\|FS:\d+,\d+(\|Pn:[XYZPDHRS]+)?"
    r"(\|WCO:-?\d+\.\d{3},-?\d+\.\d{3},-?\d+\.\d{3})?(\|Ov:\d+,\d+,\d+)?(\|A:[SCFM]+)?>$"
)

FACTORY = ["$0=10", "$1=25", "$2=0", "$3=0", "$4=0", "$5=0", "$6=0", "$10=1", "$11=0.010", "$12=0.002",
           "$13=0", "$20=0", "$21=0", "$22=0", "$23=0", "$24=25.000", "$25=500.000", "$26=250", "$27=1.000",
           "$30=1000", "$31=0", "$32=0", "$100=250.000", "$101=250.000", "$102=250.000", "$110=500.000",
           "$111=500.000", "$112=500.000", "$120=10.000", "$121=10.000", "$122=10.000", "$130=200.000",
           "$131=200.000", "$132=200.000"]


def test_banner_bytes_after_soft_reset(grbl_sim, connect):
    sim = grbl_sim(time_scale=10)
    c = connect(sim, reset=False)
    c.write(b"\x18")
    deadline = time.monotonic() + 5
    raw = b""
    while b"help]\r\n" not in raw and time.monotonic() < deadline:
        raw += c.port.read(256)
    assert raw == b"\r\nGrbl 1.1h ['$' for help]\r\n"


def test_factory_settings_and_build_info(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10))
    assert c.command("$$") == FACTORY + ["ok"]
    assert c.command("$I") == ["[VER:1.1h.20190830:]", "[OPT:V,15,128]", "ok"]
    assert c.command("$") == ["[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]", "ok"]


def test_setting_validation_like_firmware(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10))
    assert c.command("$20=1") == ["error:10"]          # soft limits need homing
    assert c.command("$0=2") == ["error:6"]            # step pulse < 3 us
    assert c.command("$110=-5") == ["error:4"]         # negative value
    assert c.command("$103=5") == ["error:3"]          # no fourth axis
    assert c.command("$7=1") == ["error:3"]            # no such setting
    assert c.command("$110=abc") == ["error:2"]
    assert c.command("$110=3000") == ["ok"]
    assert c.command("$22=1") == ["ok"]
    assert c.command("$20=1") == ["ok"]
    assert c.command("$22=0") == ["ok"]                # disabling homing forces soft limits off
    lines = c.command("$$")
    assert "$110=3000.000" in lines and "$20=0" in lines and "$22=0" in lines


def test_gc_report_follows_modal_changes(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10))
    assert c.command("$G") == ["[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]", "ok"]
    assert c.command("G91 G18 G55 F250 S300 M3 M8") == ["ok"]
    assert c.command("G1") == ["ok"]
    assert c.command("$G") == ["[GC:G1 G55 G18 G21 G91 G94 M3 M8 T0 F250 S300]", "ok"]
    assert c.command("G1 Q1") == ["error:20"]          # unsupported word letter... or command
    assert c.command("$G")[0] == "[GC:G1 G55 G18 G21 G91 G94 M3 M8 T0 F250 S300]"  # rejected line changed nothing


def test_status_report_fields_and_intermittent_wco_ov(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10))
    reports = [c.status() for _ in range(12)]
    for r in reports:
        assert STATUS_RE.match(r), r
    assert reports[0] == "<Idle|MPos:0.000,0.000,0.000|FS:0,0|WCO:0.000,0.000,0.000>"
    assert reports[1] == "<Idle|MPos:0.000,0.000,0.000|FS:0,0|Ov:100,100,100>"
    assert reports[2] == "<Idle|MPos:0.000,0.000,0.000|FS:0,0>"
    wco_at = [i for i, r in enumerate(reports) if "WCO:" in r]
    assert wco_at == [0, 10]                            # REPORT_WCO_REFRESH_IDLE_COUNT = 10
    # a work offset change forces WCO into the next report; WPos with $10=0, Bf with $10 bit 1
    assert c.command("G10 L20 P1 X5 Y6") == ["ok"]
    r = c.status()
    assert "|WCO:-5.000,-6.000,0.000" in r
    assert c.command("$10=2") == ["ok"]
    r = c.status()
    assert r.startswith("<Idle|WPos:5.000,6.000,0.000|Bf:15,128|FS:0,0"), r
    # an override change forces Ov into the next report
    c.write(bytes([0x91]))
    time.sleep(0.1)
    assert "|Ov:110,100,100" in c.status()


def test_ngc_parameters_and_startup_lines(grbl_sim, connect):
    sim = grbl_sim(time_scale=10)
    c = connect(sim)
    assert c.command("G10 L2 P2 X-10 Y-20 Z-1") == ["ok"]
    lines = c.command("$#")
    assert lines[0] == "[G54:0.000,0.000,0.000]"
    assert lines[1] == "[G55:-10.000,-20.000,-1.000]"
    assert lines[6:] == ["[G28:0.000,0.000,0.000]", "[G30:0.000,0.000,0.000]", "[G92:0.000,0.000,0.000]",
                         "[TLO:0.000]", "[PRB:0.000,0.000,0.000:0]", "ok"]
    assert c.command("$N") == ["$N0=", "$N1=", "ok"]
    assert c.command("$N0=G20 G91") == ["ok"]
    assert c.command("$N1=G1") == ["error:22"]        # startup blocks are validated (no feed rate)
    c.write(b"\x18")
    got = c.wait_for(lambda s: s.startswith(">"))
    assert got[-2:] == ["Grbl 1.1h ['$' for help]", ">G20G91:ok"]
    assert c.command("$G")[0].startswith("[GC:G0 G54 G17 G20 G91")


def test_check_mode_parses_but_moves_nothing(grbl_sim, connect):
    sim = grbl_sim(time_scale=10)
    c = connect(sim)
    assert c.command("$C") == ["[MSG:Enabled]", "ok"]
    assert c.status().startswith("<Check|")
    assert c.command("G0 X-50 Y-50") == ["ok"]
    assert c.command("G1 X-10") == ["error:22"]        # undefined feed rate
    assert c.command("G1 X-10 F300") == ["ok"]
    assert c.command("G4 P5") == ["ok"]                 # no dwell either
    assert c.command("G2 X-20 Y-10 R100") == ["ok"]
    assert c.status().startswith("<Check|MPos:0.000,0.000,0.000")
    c.write(b"$C\n")
    got = c.wait_for(lambda s: s.startswith("Grbl"))
    assert got == ["[MSG:Disabled]", "ok", "Grbl 1.1h ['$' for help]"]
    assert c.status().startswith("<Idle|MPos:0.000,0.000,0.000")
    assert sim.executed == []
    assert c.command("$G")[0] == "[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]"   # leaving check mode resets


def test_empty_lines_comments_and_overflow(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10))
    assert c.command("") == ["ok"]
    assert c.command("(just a comment)") == ["ok"]
    assert c.command("%") == ["error:1"]
    assert c.command("G0 X-1 " + "(" + "c" * 100 + ")") == ["ok"]      # comments do not count
    assert c.command("G0X-1.0000000" + "0" * 70) == ["error:11"]          # > 79 characters after cleaning
    c.write(b"G0X-2\r\n")                                                  # CR LF is two line ends: two oks
    assert c.readline() == "ok" and c.readline() == "ok"


def test_alarm_power_up_with_homing_enabled_and_home_cycle(grbl_sim, connect):
    sim = grbl_sim(time_scale=50, settings={22: 1})
    c = connect(sim)
    assert c.readline() == "[MSG:'$H'|'$X' to unlock]"
    assert c.status().startswith("<Alarm|")
    assert c.command("G0 X-1") == ["error:9"]
    t0 = time.monotonic()
    assert c.command("$H", timeout=30) == ["ok"]
    assert time.monotonic() - t0 > 0.05                 # homing takes simulated time
    assert c.status().startswith("<Idle|MPos:-1.000,-1.000,-1.000")   # pulled off $27 from the switches
    assert c.command("G0 X-5") == ["ok"]


def test_home_disabled_and_unlock(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10))
    assert c.command("$H") == ["error:5"]
    assert c.command("$X") == ["ok"]                    # no alarm: no effect
    assert c.command("$RST=x") == ["error:3"]


def test_client_can_close_and_reopen_the_port(grbl_sim, connect):
    sim = grbl_sim(time_scale=10)
    c = connect(sim)
    assert c.command("G0 X-3") == ["ok"]
    c.close()
    time.sleep(0.1)
    c2 = connect(sim, reset=False)
    assert c2.command("$G")[-1] == "ok"
    s = serial.Serial(sim.path, 115200, timeout=1)
    s.close()
    assert c2.command("$G")[-1] == "ok"
    assert c2.command("$I")[-1] in ("ok", "error:8")      # error:8 while the G0 still runs, as the firmware


def test_line_number_and_inch_reports(grbl_sim, connect):
    sim = grbl_sim(time_scale=2)
    c = connect(sim)
    assert c.command("N42 G1 X-20 F600") == ["ok"]
    deadline = time.monotonic() + 10
    while "|Ln:42|" not in (r := c.status()):
        assert time.monotonic() < deadline, r
    assert c.command("$13=1") == ["error:8"]            # settings only when idle
    sim.config.time_scale = 50
    deadline = time.monotonic() + 10
    while not (r := c.status()).startswith("<Idle"):
        assert time.monotonic() < deadline, r
    assert c.command("$13=1") == ["ok"]
    r = c.status()
    assert r.startswith("<Idle|MPos:-0.7874,0.0000,0.0000|FS:0.0,0")   # 20 mm in inches, 4 decimals
    assert "|Ln:" not in r                                                # no block executing
    assert sim.executed[0]["line"] == 42


def test_restore_commands_reset_the_controller(grbl_sim, connect):
    c = connect(grbl_sim(time_scale=10, settings={110: 3000}))
    assert c.command("G10 L2 P1 X-5") == ["ok"]
    assert c.command("$N0=G91") == ["ok"]
    c.write(b"$RST=#\n")
    assert c.wait_for(lambda s: s.startswith("Grbl")) == ["[MSG:Restoring defaults]", "ok", "Grbl 1.1h ['$' for help]"]
    assert c.readline() == ">G91:ok"                    # startup lines survive $RST=#
    assert c.command("$#")[0] == "[G54:0.000,0.000,0.000]"
    assert "$110=3000.000" in c.command("$$")
    c.write(b"$RST=$\n")
    c.wait_for(lambda s: s.startswith("Grbl"))
    assert c.readline() == ">G91:ok"
    assert "$110=500.000" in c.command("$$")
    c.write(b"$RST=*\n")
    c.wait_for(lambda s: s.startswith("Grbl"))
    assert c.command("$N") == ["$N0=", "$N1=", "ok"]
