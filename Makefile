# Two entry points, both self-contained on a fresh machine:
#   make demo   - create .venv, install stlopt with BO / CMA-ES / plotting, run the
#                 reduced paper study on the planar environment, write report/ and
#                 print Table II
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
$(VENV)/.stamp-demo: pyproject.toml | $(PY)
	$(PIP) install --quiet -e '.[torch,bo,cma,plot]'
	touch $@

$(VENV)/.stamp-test: pyproject.toml | $(PY)
	$(PIP) install --quiet -e '.[test]'
	touch $@

DEMO_DB ?= results-demo.db

demo: $(VENV)/.stamp-demo
	$(VENV)/bin/stlopt study examples/demo-study.toml --db $(DEMO_DB) --workers 2
	$(VENV)/bin/stlopt properties --samples 60 --out report-properties.json > /dev/null
	$(VENV)/bin/stlopt report $(DEMO_DB) -o report --properties report-properties.json
	$(VENV)/bin/stlopt summary $(DEMO_DB)

test: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check src tests bench
	$(PY) -m pytest -q

bench: $(VENV)/.stamp-test
	$(PY) bench/robustness.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
