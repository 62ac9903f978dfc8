# Two commands do all of the set-up on a fresh Debian machine (as root):
#   make mission   install, then run a full mission on the default scenario
#                  (FIDELITY=physics for the pybullet world; OUT=DIR for the outputs)
#   make test      install, then run the test suite
# Re-running either is fast: the install step is skipped while pyproject.toml
# and requirements.lock are unchanged.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.sunsync-installed
DEPS   := $(VENV)/.deps-installed
# A strict editable install links each source file; a new or removed module
# needs a re-link (a few seconds), so the link depends on the file list.
SOURCES := $(shell find datasets sim planning localization perception navigation sunsync \
             -name '*.py' -o -name '*.msg' -o -name '*.toml' 2>/dev/null | sort)
LINKED  := $(VENV)/.linked-$(shell echo $(SOURCES) | cksum | cut -d' ' -f1)
OUT    ?= runs/default
# kinematic: about a minute; physics: the whole robot in pybullet, two hours or more
FIDELITY ?= kinematic

.PHONY: mission test install system-deps lint clean

mission: $(STAMP)
	$(BIN)/sunsync mission run --fidelity $(FIDELITY) --out $(OUT)

test: $(STAMP)
	$(BIN)/pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	cd build/__editable__.sunsync-0.1.0-py3-none-any && $(CURDIR)/$(BIN)/mypy --config-file $(CURDIR)/pyproject.toml

install: $(STAMP)

# Shared libraries that the wheels load but do not ship (found by importing
# every wheel on a clean Debian 12): open3d needs libusb-1.0.so.0.
system-deps:
	@if ldconfig -p | grep -q 'libusb-1.0.so.0'; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing libusb-1.0-0 (needed by open3d)"; \
	  apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 || \
	  { apt-get update -q >/dev/null && apt-get install -y -q libusb-1.0-0 >/dev/null; }; \
	else \
	  echo "error: libusb-1.0.so.0 is missing; install your distribution's libusb-1.0 package (see README, 'Set-up by hand')" >&2; exit 1; \
	fi

$(STAMP): $(DEPS) $(LINKED)
	touch $@

$(DEPS): requirements.lock | system-deps
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check --upgrade pip
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements.lock
	touch $@

$(LINKED): $(DEPS) pyproject.toml
	rm -f $(VENV)/.linked-*
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation \
	  --config-settings editable_mode=strict -e .
	touch $@

clean:
	rm -rf $(VENV) build *.egg-info
