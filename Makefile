# HandAR developer entry points. Every target creates/uses the local virtual environment .venv with pinned versions.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.handar-installed

.PHONY: venv demo test dist dist-all bench clean

venv: $(STAMP)

$(STAMP): requirements.txt pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $(STAMP)

## The main job: the end-to-end demo.
demo: $(STAMP)
	$(BIN)/python -m blender_handar demo --out out/demo

## The whole test suite.
test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

## The Blender extension zip for Linux x86_64 (dist/handar-<version>.zip), validated with Blender's own tool.
dist: $(STAMP)
	$(BIN)/python tools/build_extension.py

## Per-platform zips (Linux, Windows, macOS arm64 and x86_64), each with its own OpenCV wheel.
dist-all: $(STAMP)
	$(BIN)/python tools/build_extension.py --all-platforms

bench: $(STAMP)
	$(BIN)/python -m blender_handar bench

clean:
	rm -rf dist build wheels out .pytest_cache
