# Aesthetic Edits: developer tasks. Needs only Python 3.11 (bpy 5.0.1 ships cp311 wheels only).
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.requirements-installed
SCRIPTS := $(VENV)/lib/python3.11/site-packages/bpy/5.0/scripts
EXT_TOOL := $(PY) $(SCRIPTS)/addons_core/bl_pkg/cli/blender_ext.py
# Blender's own list of valid manifest tags (the standalone tool skips the tag check without it).
EXT_TAGS := --valid-tags $(SCRIPTS)/modules/_bpy_internal/extensions/tags.py

NO_PY311 = Python 3.11 is required ('$(PYTHON)' is missing or not 3.11): run make PYTHON=/path/to/python3.11 ...

.PHONY: venv test test-compat soak demo bench validate extension clean

venv: $(STAMP)

# The console entry point `aesthetic-edits` (batch/launcher) is installed editable from this tree, with the pinned
# setuptools and wheel (no build isolation: nothing unpinned is fetched).
$(STAMP): requirements.txt pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null || { echo "$(NO_PY311)" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	touch $@

test: venv
	$(PY) -m pytest $(ARGS)

# The whole suite with many more generated cases in every property test (not part of `make test`); prints the
# cases each ran and, on a failure, the falsifying example with its reproduce blob. `make soak SEED=n` repeats a run.
soak: venv
	@seed=$${SEED:-$$(date +%s)}; echo "soak: hypothesis seed $$seed (repeat with: make soak SEED=$$seed)"; \
	AESTHETIC_EDITS_SOAK=1 $(PY) -m pytest -q -p no:cacheprovider --hypothesis-seed=$$seed $(ARGS)

# Older Blender releases that the manifest's minimum promises: one venv each (.venv-4.5, .venv-4.4), pinned by
# requirements-<version>.txt. test-compat runs the Blender-layer tests (marker `blender`) in each and fails if any does.
COMPAT_VERSIONS := 4.5 4.4
COMPAT_STAMPS := $(foreach v,$(COMPAT_VERSIONS),.venv-$(v)/.requirements-installed)
# Seconds per release (each takes 1-2 minutes here): a wheel that hangs fails the run instead of stalling CI.
COMPAT_TIMEOUT := 900

.venv-%/.requirements-installed: requirements-%.txt pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null || { echo "$(NO_PY311)" >&2; exit 1; }
	$(PYTHON) -m venv .venv-$*
	.venv-$*/bin/python -m pip install --disable-pip-version-check -q -r requirements-$*.txt
	.venv-$*/bin/python -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	touch $@

test-compat: $(COMPAT_STAMPS)
	@failed=""; for v in $(COMPAT_VERSIONS); do \
	  echo "== Blender $$v: Blender-layer tests"; \
	  timeout $(COMPAT_TIMEOUT) .venv-$$v/bin/python -m pytest -m blender $(ARGS) || failed="$$failed $$v"; \
	done; \
	if [ -n "$$failed" ]; then echo "test-compat failed on Blender$$failed" >&2; exit 1; fi

demo: venv
	$(PY) -m demo $(ARGS)

bench: venv
	$(PY) -m bench $(ARGS)

validate: venv
	$(EXT_TOOL) validate $(EXT_TAGS) .

extension: validate
	mkdir -p dist
	$(EXT_TOOL) build $(EXT_TAGS) --source-dir . --output-dir dist

clean:
	rm -rf $(VENV) $(foreach v,$(COMPAT_VERSIONS),.venv-$(v)) dist build .pytest_cache .hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
