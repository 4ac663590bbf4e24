# hydroleg: `make run` and `make test` are all a new user needs (see README.md).
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out
# The lock: the exact versions CI tested, for the packages and for pip's isolated build environments
LOCK   := constraints.txt
export PIP_CONSTRAINT       := $(abspath $(LOCK))
export PIP_BUILD_CONSTRAINT := $(abspath $(LOCK))
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: env build run test bench soak clean lock cross-tools

$(STAMP): pyproject.toml $(LOCK)
	@# OSP libcosim (libcosimpy, used by the interoperability tests) needs Debian's libtbb12
	@ldconfig -p | grep -q 'libtbb.so.12' || (apt-get update -qq && apt-get install -y -qq libtbb12) || \
		echo "warning: libtbb12 missing and not installable here; the libcosim tests will be skipped"
	python3 -m venv $(VENV)
	$(PY) -m pip install -q pip setuptools
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

env: $(STAMP)

build: env
	$(VENV)/bin/hydroleg build

run: build
	$(VENV)/bin/hydroleg run all --out $(OUT)
	$(PY) -m hydroleg.ssp.experiments.results_md $(OUT) docs/results.md

test: build
	$(PY) -m pytest -q tests

bench: build
	$(VENV)/bin/hydroleg bench --out $(OUT)

soak: build
	$(VENV)/bin/hydroleg soak --out $(OUT)

clean:
	rm -rf build $(OUT)

# The cross compilers and emulators for the win64 and aarch64-linux binaries of the native FMUs
# (Debian packages, as root; fmus/native.py CROSS_PACKAGES); then `make build` ships those platforms.
CROSS_PACKAGES := gcc-mingw-w64-x86-64 wine64 gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user
cross-tools:
	@if [ "$$(id -u)" != 0 ]; then echo "run as root: sudo make cross-tools (apt-get install $(CROSS_PACKAGES))"; exit 1; fi
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(CROSS_PACKAGES) >/dev/null

# Refresh the lock: resolve pyproject.toml's ranges anew in a scratch venv and freeze it.
# Then `make test` (it reinstalls .venv from the new lock) and commit constraints.txt.
lock: export PIP_CONSTRAINT :=
lock: export PIP_BUILD_CONSTRAINT :=
lock:
	rm -rf .venv-lock && python3 -m venv .venv-lock
	.venv-lock/bin/pip install -q --upgrade pip setuptools build
	.venv-lock/bin/pip install -q '.[test]'
	{ sed -n '/^#/p' $(LOCK); .venv-lock/bin/pip freeze --all --exclude hydroleg; } > $(LOCK).new
	mv $(LOCK).new $(LOCK) && rm -rf .venv-lock
	@echo "lock refreshed: review 'git diff $(LOCK)', run 'make test', commit"
