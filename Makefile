# The two commands of the README: `make demo` and `make test`. Each sets up .venv first.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.a2r-installed

export NUMBA_CACHE_DIR        ?= $(CURDIR)/.a2r/numba-cache
export PREFECT_HOME           ?= $(CURDIR)/.a2r/prefect
export PREFECT_SERVER_ANALYTICS_ENABLED = false
export MLFLOW_DISABLE_TELEMETRY = true
export DVC_NO_ANALYTICS       = 1
export DVC_SITE_CACHE_DIR     ?= $(CURDIR)/.dvc/site-cache

.PHONY: setup test demo bench clean

setup: $(STAMP)

# Reinstall only when the project or its pins change; a second `make setup` does nothing.
$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

test: setup
	$(BIN)/ruff format --check a2r flows bench tests dcc
	$(BIN)/ruff check --select F,E9,I001 a2r flows bench tests dcc
	$(BIN)/python -m pytest -q

# The demo on the embedded default: generate the demo show (two characters, real speech,
# animator-style keys), ingest it into validated tables versioned with DVC, train, evaluate and
# register every region of mira (the first versions become champions), then animate two held-out
# pick-up lines from the champions: one with a fixed emotion mix, one whose emotion changes in
# the middle; keys as .anim, .ma and a2r.keys/1 JSON, previews as PNG and MP4 (with the audio).
DEMO_OUT = .a2r/demo
LINES    = data/shots/mira
demo: setup
	@mkdir -p $(DEMO_OUT)
	$(BIN)/a2r demo-show --out data/shots --size small --seed 0 --pictures $(DEMO_OUT)
	$(BIN)/a2r ingest
	$(BIN)/a2r train mira
	$(BIN)/a2r animate $(LINES)/pickup_08/audio.wav --character mira --emotion happy=0.8 --emotion surprised=0.2 \
	  --start-frame 1001 --out $(DEMO_OUT)/mix.anim --out $(DEMO_OUT)/mix.ma --out $(DEMO_OUT)/mix.json \
	  --preview $(DEMO_OUT)/mix.png --preview $(DEMO_OUT)/mix.mp4
	$(BIN)/a2r animate $(LINES)/pickup_09/audio.wav --character mira --emotion happy=1@1001 --emotion sad=1@1040 \
	  --start-frame 1001 --out $(DEMO_OUT)/change.anim --out $(DEMO_OUT)/change.ma --out $(DEMO_OUT)/change.json \
	  --preview $(DEMO_OUT)/change.png --preview $(DEMO_OUT)/change.mp4
	@echo
	@echo "What the demo made, and where:"
	@echo "  the demo show      data/shots/ (mira, bolt); pictures $(DEMO_OUT)/mira.png, $(DEMO_OUT)/bolt.png"
	@echo "  tables             data/tables/ (quarantine reports in data/quarantine/)"
	@echo "  models             models/mira-*/, registered as a2r-mira-<region> (a2r models)"
	@echo "  evaluation         metrics/mira-*.json, plots/mira-*/"
	@echo "  keys, fixed mix    $(DEMO_OUT)/mix.{anim,ma,json}, previews $(DEMO_OUT)/mix.png, $(DEMO_OUT)/mix.mp4"
	@echo "  keys, happy to sad $(DEMO_OUT)/change.{anim,ma,json}, previews $(DEMO_OUT)/change.png, $(DEMO_OUT)/change.mp4"
	@echo "  MLflow UI          $(BIN)/mlflow ui --backend-store-uri sqlite:///.a2r/mlflow.db"
	@echo "  Prefect UI         PREFECT_HOME=.a2r/prefect $(BIN)/prefect server start"

bench: setup
	$(BIN)/python bench/curves.py
	$(BIN)/python bench/ingest.py
	$(BIN)/python bench/demo_show.py
	$(BIN)/python bench/train.py
	$(BIN)/python bench/animate.py
	$(BIN)/python bench/robust.py
	$(BIN)/python bench/retrain.py

clean:
	rm -rf .a2r .pytest_cache .hypothesis

# The Blender tests' venv: Blender 5.0 as a Python module (bpy pins numpy < 2, so it cannot share .venv),
# reinstalled only when dcc/blender/requirements.txt changes. `make test` builds it, so CI runs those tests.
BLENDER_VENV  = .venv-blender
BLENDER_STAMP = $(BLENDER_VENV)/.a2r-installed

.PHONY: blender-setup
blender-setup: $(BLENDER_STAMP)

$(BLENDER_STAMP): dcc/blender/requirements.txt
	@test -x $(BLENDER_VENV)/bin/python || $(PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r dcc/blender/requirements.txt
	@touch $(BLENDER_STAMP)

test: blender-setup
