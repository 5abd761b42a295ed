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

.PHONY: venv test test-compat soak demo bench wheels validate extension clean

venv: $(STAMP)

# The console entry point `aesthetic-edits` (batch/launcher) is installed editable from this tree, with the pinned
# setuptools and wheel (no build isolation: nothing unpinned is fetched).
$(STAMP): requirements.txt pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null || { echo "$(NO_PY311)" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	touch $@

test: venv wheels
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

test-compat: $(COMPAT_STAMPS) wheels
	@failed=""; for v in $(COMPAT_VERSIONS); do \
	  echo "== Blender $$v: Blender-layer tests"; \
	  timeout $(COMPAT_TIMEOUT) .venv-$$v/bin/python -m pytest -m blender $(ARGS) || failed="$$failed $$v"; \
	done; \
	if [ -n "$$failed" ]; then echo "test-compat failed on Blender$$failed" >&2; exit 1; fi

demo: venv
	$(PY) -m demo $(ARGS)

bench: venv
	$(PY) -m bench $(ARGS)

# The wheels the extension bundles (mujoco-core only: README "Shipping the extension"), pinned and hashed by
# wheels.lock, downloaded from PyPI once into wheels/ (git-ignored) for every platform in WHEEL_PLATFORMS. A fresh
# download is checked by pip against the hashes, then the folder must hold exactly the lock's files; every later
# `make wheels` checks the sha256 of each file again (cheap) and fails loudly on any difference.
WHEEL_PLATFORMS := manylinux_2_28_x86_64 win_amd64 macosx_11_0_arm64
WHEELS_STAMP := wheels/.downloaded
WHEELS_LOCKED = grep -v '^\#' wheels.lock | grep .
WHEELS_CHECK = $(WHEELS_LOCKED) | (cd $(1) && sha256sum --quiet --strict -c -) && \
	test "$$(ls $(1) | LC_ALL=C sort)" = "$$($(WHEELS_LOCKED) | awk '{print $$2}' | LC_ALL=C sort)" || \
	{ echo "$(1)/ does not hold exactly the wheels in wheels.lock (rm -rf wheels && make wheels)" >&2; exit 1; }

wheels: $(WHEELS_STAMP)
	@$(call WHEELS_CHECK,wheels)

$(WHEELS_STAMP): wheels.lock
	rm -rf wheels wheels.part
	mkdir wheels.part
	$(WHEELS_LOCKED) | awk '{split($$2, p, "-"); r = p[1] "==" p[2]; h[r] = h[r] " --hash=sha256:" $$1} \
	  END {for (r in h) print r h[r]}' > wheels.requirements.part
	for platform in $(WHEEL_PLATFORMS); do \
	  $(PYTHON) -m pip download --disable-pip-version-check -q --require-hashes --only-binary=:all: --no-deps \
	    --platform $$platform --python-version 3.11 --implementation cp --abi cp311 \
	    -d wheels.part -r wheels.requirements.part || exit 1; \
	done
	rm wheels.requirements.part
	@$(call WHEELS_CHECK,wheels.part)
	mv wheels.part wheels
	touch $@

validate: venv wheels
	$(EXT_TOOL) validate $(EXT_TAGS) .

# One zip per platform (Blender's split-platform build: each holds only that platform's wheels), sizes printed.
extension: validate
	mkdir -p dist
	rm -f dist/aesthetic_edits-*.zip
	$(EXT_TOOL) build $(EXT_TAGS) --split-platforms --source-dir . --output-dir dist
	@for z in dist/aesthetic_edits-*.zip; do wc -c < $$z | awk -v z=$$z '{printf "%s  %.1f MB (%d bytes)\n", z, $$1 / 1e6, $$1}'; done

clean:
	rm -rf $(VENV) $(foreach v,$(COMPAT_VERSIONS),.venv-$(v)) dist build wheels wheels.part wheels.requirements.part .pytest_cache .hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
