# Two entry points, both self-contained on a fresh machine:
#   make demo   - create .venv, install stlopt, run the demo
#   make test   - create .venv, install the test extras, run ruff and the tests
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip --disable-pip-version-check

.PHONY: demo test lint bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

# stamp files: reinstall only when the project's own metadata changes
$(VENV)/.stamp-base: pyproject.toml | $(PY)
	$(PIP) install --quiet -e .
	touch $@

$(VENV)/.stamp-test: pyproject.toml | $(PY)
	$(PIP) install --quiet -e '.[test]'
	touch $@

demo: $(VENV)/.stamp-base
	$(VENV)/bin/stlopt demo

test: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check src tests bench
	$(PY) -m pytest -q

bench: $(VENV)/.stamp-test
	$(PY) bench/robustness.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
