# Two commands do everything on a fresh machine:
#   make demo   - set up and run the main job on the embedded default data
#   make test   - set up and run the whole test suite (what .ci/run calls)
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.hipkin-installed
# The core profile (base install + test extras, no torch): the suite must pass there too.
CORE_VENV ?= .venv-core
CORE_STAMP := $(CORE_VENV)/.hipkin-installed

.PHONY: install weights demo test test-core test-blazepose clean

$(STAMP): pyproject.toml examples/hipkin-one-euro/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,train,lint,vision,yolo-weights,cluster,c3d,blazepose]' -e examples/hipkin-one-euro
	touch $(STAMP)

# BlazePose GHUM (the default chain's 2D model): its files come from the npm package that ships them,
# verified against the catalogue's sha256 (a no-op once cached). Without npm the label chains fall back to
# YOLO11n-pose and say so; the tests that need the files skip with that reason.
weights: $(STAMP)
	@for variant in lite full heavy; do \
		$(VENV)/bin/hipkin models download blazepose-$$variant --from npm || \
		echo "warning: blazepose-$$variant not fetched (needs npm); hipkin label falls back to yolo-pose"; \
	done

install: $(STAMP) weights

demo: $(STAMP) weights
	$(VENV)/bin/hipkin demo --out demo-output --force  # the Makefile's own folder: a rerun replaces it

test: $(STAMP) weights
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m mypy
	$(PY) -m pytest tests examples/hipkin-one-euro/tests
	$(MAKE) --no-print-directory test-core
	$(MAKE) --no-print-directory test-blazepose

$(CORE_STAMP): pyproject.toml examples/hipkin-one-euro/pyproject.toml
	$(PYTHON) -m venv $(CORE_VENV)
	$(CORE_VENV)/bin/python -m pip install --quiet -e '.[test,video,c3d]' -e examples/hipkin-one-euro
	touch $(CORE_STAMP)

# The suite without torch: torch-needing tests skip, each with its reason.
test-core: $(CORE_STAMP)
	@$(CORE_VENV)/bin/python -c "import importlib.util as u, sys; sys.exit('torch is installed in $(CORE_VENV)' if u.find_spec('torch') else 0)"
	$(CORE_VENV)/bin/python -m pytest tests examples/hipkin-one-euro/tests

# hipkin-blazepose in its own environment: mediapipe brings opencv-contrib-python, which would
# overwrite the main venv's cv2 (opencv-python from ultralytics).
BLAZEPOSE_VENV ?= .venv-blazepose
BLAZEPOSE_STAMP := $(BLAZEPOSE_VENV)/.hipkin-installed

$(BLAZEPOSE_STAMP): pyproject.toml examples/hipkin-blazepose/pyproject.toml
	$(PYTHON) -m venv $(BLAZEPOSE_VENV)
	$(BLAZEPOSE_VENV)/bin/python -m pip install --quiet -e '.[test]' -e 'examples/hipkin-blazepose[detector,test]'
	touch $(BLAZEPOSE_STAMP)

# Its tests; the crops' detector (YOLO11n-pose on onnxruntime) is exported once by the main venv.
test-blazepose: $(STAMP) $(BLAZEPOSE_STAMP)
	$(PY) -c "from hipkin_plugins.detectors.yolo_onnx import export_yolo_onnx; export_yolo_onnx('yolo11n-pose')"
	$(BLAZEPOSE_VENV)/bin/python -m pytest examples/hipkin-blazepose/tests

clean:
	rm -rf $(VENV) $(CORE_VENV) $(BLAZEPOSE_VENV) demo-output .pytest_cache
