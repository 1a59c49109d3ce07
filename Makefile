# ornithopter: every target creates the virtual environment if it is missing and
# installs the project into it, so each works on a fresh machine by itself.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench lint warm clean browser

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install -e ".[test]"
	touch $(STAMP)

warm: $(STAMP)
	$(PY) -m ornithopter._warm

demo: warm
	$(VENV)/bin/ornithopter demo --out results

# Debian's chromium for the report's browser test (driven by Playwright through
# /usr/bin/chromium; no browser download). The machines run as root.
browser:
	@command -v chromium >/dev/null 2>&1 || (command -v apt-get >/dev/null 2>&1 && \
		apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium) || \
		echo "warning: chromium could not be installed (no package manager?)"

test: warm browser
	$(PY) -m ruff check .
	$(PY) -m pytest -n 2 --durations=15

bench: warm
	$(PY) benchmarks/run_all.py

lint: $(STAMP)
	$(PY) -m ruff check .

clean:
	rm -rf $(VENV) results .pytest_cache
