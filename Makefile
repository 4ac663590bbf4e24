# hydroleg: `make run` and `make test` are all a new user needs (see README.md).
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: env build run test bench soak clean

$(STAMP): pyproject.toml
	@# OSP libcosim (libcosimpy, used by the interoperability tests) needs Debian's libtbb12
	@ldconfig -p | grep -q 'libtbb.so.12' || (apt-get update -qq && apt-get install -y -qq libtbb12) || \
		echo "warning: libtbb12 missing and not installable here; the libcosim tests will be skipped"
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

env: $(STAMP)

build: env
	$(PY) -m fmus.build

run: build
	$(VENV)/bin/hydroleg run all --out $(OUT)

test: build
	$(PY) -m pytest -q tests

bench: build
	$(VENV)/bin/hydroleg bench --out $(OUT)

soak: build
	$(VENV)/bin/hydroleg soak --out $(OUT)

clean:
	rm -rf build $(OUT)
