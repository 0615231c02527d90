"""``cellctl sim grbl`` as a real subprocess: prints the pty path, makes the symlink, stops on SIGTERM."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from simulators.grbl.testing import GrblClient

CMD = [sys.executable, "-m", "cellctl.cli", "sim", "grbl"]
ROOT = Path(__file__).resolve().parents[2]


def _start(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(CMD + args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_cli_runs_until_sigterm(tmp_path):
    link = tmp_path / "grbl"
    log = tmp_path / "exec.jsonl"
    settings = tmp_path / "settings.txt"
    settings.write_text("; test machine\n$110=3000\n$120 = 50   (fast)\n\n")
    proc = _start(["--link", str(link), "--time-scale", "20", "--executed-log", str(log),
                   "--settings", str(settings), "--error-at-line", "3:20"])
    try:
        path = proc.stdout.readline().strip()          # type: ignore[union-attr]
        assert path.startswith("/dev/pts/"), path
        assert os.path.realpath(link) == path
        c = GrblClient(str(link))
        assert "$110=3000.000" in c.command("$$") and "$120=50.000" in c.command("$$")
        assert c.command("G1 X-5 F1000") == ["error:20"]   # line 3 (after two $$): injected
        assert c.command("G1 X-5 F1000") == ["ok"]
        deadline = time.monotonic() + 10
        while not log.exists() or not log.read_text().strip():
            assert time.monotonic() < deadline
            time.sleep(0.02)
        rec = json.loads(log.read_text().splitlines()[0])
        assert rec["line"] == 4 and rec["end"] == [-5.0, 0.0, 0.0]
        c.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert not link.exists() and not link.is_symlink()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_cli_bad_settings_file_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("$110=3000\nG0 X1\n")
    proc = _start(["--settings", str(bad)])
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"{bad}:2" in lines[0]
    rejected = tmp_path / "rejected.txt"
    rejected.write_text("$0=1\n")
    proc = _start(["--settings", str(rejected)])
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "error:6" in err and len(err.strip().splitlines()) == 1
