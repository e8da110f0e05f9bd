# Two entry points, both self-contained on a fresh machine:
#   make demo   - create .venv, install stlopt with torch / CMA-ES / plotting, run the
#                 reduced paper study on the planar environment, write report/ and
#                 print Table II
#   make test   - create .venv, install the test extras, run ruff and the tests
#                 (the tests include the documentation's code blocks and its build)
#   make docs   - create .venv, install the docs extras, draw the figures, write the
#                 CLI reference and build the site into site/ (mkdocs --strict)
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip --disable-pip-version-check

.PHONY: demo test lint bench clean system-deps docs

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

# stamp files: reinstall only when the project's own metadata changes
# bo and cbo need no extra; torch is for the property audit (stlopt properties)
# --no-compile: byte-compiling all of torch's sources at install cost the demo about 15 s;
# Python compiles the modules it imports on first use instead (a few hundred, once)
$(VENV)/.stamp-demo: pyproject.toml | $(PY)
	$(PIP) install --quiet --no-compile -e '.[torch,cma,plot]'
	touch $@

$(VENV)/.stamp-test: pyproject.toml | $(PY)
	$(PIP) install --quiet -e '.[test]'
	touch $@

# the site's figures are drawn with matplotlib (the plot extra)
$(VENV)/.stamp-docs: pyproject.toml | $(PY)
	$(PIP) install --quiet -e '.[docs,plot]'
	touch $@

DEMO_DB ?= results-demo.db

# the property audit (one process, one torch thread) runs beside the study, in the time the
# study's last runs leave a core idle; its output goes to report-properties.log, shown if
# it fails
demo: $(VENV)/.stamp-demo
	@echo "stlopt properties --samples 60 (beside the study; log: report-properties.log)"
	@OMP_NUM_THREADS=1 $(VENV)/bin/stlopt properties --samples 60 \
	  --out report-properties.json > report-properties.log 2>&1 & props=$$!; \
	$(VENV)/bin/stlopt study examples/demo-study.toml --db $(DEMO_DB) --workers 2 \
	  || { kill $$props 2>/dev/null; exit 1; }; \
	wait $$props || { cat report-properties.log >&2; \
	  echo "make: stlopt properties failed (above)" >&2; exit 1; }
	$(VENV)/bin/stlopt report $(DEMO_DB) -o report --properties report-properties.json
	$(VENV)/bin/stlopt summary $(DEMO_DB)

# What pip cannot install: Debian's Mesa EGL (the Panda's offscreen render) and
# Chromium (the report test opens the report as a person would). Installed when
# missing and running as root; otherwise the missing package and the command to
# install it are named, and the tests that need it fail saying so.
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so.0'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null) \
	      || echo "make: could not install Mesa EGL; the Panda render test will fail" >&2; \
	  else echo "make: Mesa EGL is missing: sudo apt-get install libegl1 libegl-mesa0 \
	libgl1-mesa-dri (the Panda render test needs it)" >&2; fi; fi
	@if ! command -v chromium >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      chromium >/dev/null) \
	      || echo "make: could not install chromium; the report test will fail" >&2; \
	  else echo "make: chromium is missing: sudo apt-get install chromium (the report \
	test opens the report in it)" >&2; fi; fi

test: $(VENV)/.stamp-test system-deps
	$(VENV)/bin/ruff check src tests bench
	$(PY) -m pytest -q

# NO_MKDOCS_2_WARNING: Material's notice about its successor, printed on every build
docs: $(VENV)/.stamp-docs
	$(PY) docs/gen_figures.py
	$(PY) docs/gen_cli.py
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict -d site

bench: $(VENV)/.stamp-test
	$(PY) bench/robustness.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
