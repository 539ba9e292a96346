# The two commands of the quick start: `make run` and `make test`.
# Both create .venv on first use and install the project into it.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test install docs browser clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	PYTHONWARNINGS="ignore:Editable installation" $(BIN)/python -m pip install --quiet -e ".[test,images,study,qd,web]" -c constraints.txt
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/evofarm run darwin-e16

# Most tests wait on processes more than they compute: they run TEST_JOBS at a time (pytest-xdist);
# those that bound a time or a rate (marked serial) run alone afterwards.
TEST_JOBS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow and not serial" -n $(TEST_JOBS) --durations=15
	$(BIN)/python -m pytest -q -m "serial and not slow" --durations=5

# The generated reference page (tests/test_docs.py fails when it is stale).
docs: $(STAMP)
	$(BIN)/evofarm presets --fields > docs/experiment-fields.md

# Debian's Chromium for the browser test of `evofarm web` (tests/test_web.py), as root (`.ci/run`
# calls it); without it that one test is skipped and says why.
browser:
	@command -v chromium >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
		apt-get install -y -qq --no-install-recommends chromium >/dev/null) || \
		echo "make browser: no chromium installed; the browser test will be skipped"

clean:
	rm -rf $(VENV) build *.egg-info
