# cellctl — two-command quick start: `make demo`, `make test`.
# Each target bootstraps .venv and installs the project (with its test extra) when needed.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO_DIR ?= demo-out

.PHONY: demo test bench venv sysdeps oracle clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m cellctl.demo --out $(DEMO_DIR)

# Debian tools the tests use as independent peers (mbpoll: a Modbus master). Installed when
# missing and we may (root with apt-get); otherwise a warning, and the tests that need them fail.
# tmux: a real terminal for the TUI's test of `cellctl tui --sim` (that test fails without it).
sysdeps:
	@command -v mbpoll >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  { apt-get update -qq >/dev/null 2>&1; DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mbpoll >/dev/null 2>&1; } ; } || true
	@command -v mbpoll >/dev/null 2>&1 || echo "make sysdeps: mbpoll is missing (as root: apt-get install mbpoll);" \
	  "tests/modbus/test_mb_mbpoll.py will fail" >&2
	@command -v tmux >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  { apt-get update -qq >/dev/null 2>&1; DEBIAN_FRONTEND=noninteractive apt-get install -y -qq tmux >/dev/null 2>&1; } ; } || true
	@command -v tmux >/dev/null 2>&1 || echo "make sysdeps: tmux is missing (as root: apt-get install tmux);" \
	  "tests/tui/test_tui_tmux.py will fail" >&2

# LinuxCNC's rs274 G-code interpreter, the independent oracle of tests/gcode/test_gcode_oracle.py:
# unpacked (apt-get download + dpkg -x, not installed: the package pulls a GUI stack) into
# .deps/linuxcnc; ldd shows the one library it lacks, libboost-python, installed with apt-get (the
# exact package named in its Depends). Under CI the oracle tests fail when it is missing.
RS274_DIR := .deps/linuxcnc
RS274     := $(RS274_DIR)/usr/bin/rs274
oracle:
	@if [ -x $(RS274) ] && ! LD_LIBRARY_PATH=$(RS274_DIR)/usr/lib ldd $(RS274) | grep -q 'not found'; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  apt-get update -qq >/dev/null 2>&1; rm -rf $(RS274_DIR) && mkdir -p $(RS274_DIR) && cd $(RS274_DIR) && \
	  apt-get download -qq linuxcnc-uspace >/dev/null 2>&1 && dpkg -x linuxcnc-uspace_*.deb . && \
	  boost=$$(dpkg-deb -f linuxcnc-uspace_*.deb Depends | grep -o 'libboost-python[0-9.]*[0-9]' | head -1) && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$$boost" >/dev/null 2>&1; rm -f linuxcnc-uspace_*.deb; \
	fi; true

test: $(STAMP) sysdeps oracle
	$(PY) -m pytest -q -n 2 --dist loadfile

bench: $(STAMP)
	$(PY) bench/run_all.py

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache .deps
