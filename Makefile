# hshade: install, test, generate.
VENV   ?= .venv
PY     := $(VENV)/bin/python
PYTEST := PYTHONWARNINGS=error $(PY) -m pytest

.PHONY: install test test-slow formal formal-deep accuracy verilog clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

# the suite on every core (pytest-xdist); the Verilator builds it shares
# are cached by content and written by rename, so workers may race for one
test: install
	$(PYTEST) -n auto -m "not slow" --durations=15

test-slow: install
	$(PYTEST) -n auto -m slow

formal: install
	$(PY) -m hshade.sim.flow.formal

formal-deep: install
	$(PY) -m hshade.sim.flow.formal shader --deep

accuracy: install
	$(VENV)/bin/hshade accuracy

verilog: install
	mkdir -p build
	for u in shader log2 exp2 divider power light raster depth; do \
		$(VENV)/bin/hshade generate --unit $$u -o build/$$u.v; done

clean:
	rm -rf build .pytest_cache
