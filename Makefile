# One command each: `make demo` runs the main job on the bundled sample, `make test` runs the tests.
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -ec
# pip's machine-wide config names find-links folders that may be absent; their warnings are noise.
QUIET_PIP := 2>&1 | { grep -v '^WARNING: Location' || true; }
VENV ?= .venv
PY := $(VENV)/bin/python
export PYOPENGL_PLATFORM := egl
export TMT_CACHE_DIR ?= $(CURDIR)/.cache/tmt

.PHONY: help setup setup-train setup-bench demo test lint bench audit audit-latest eval eval-quick ablations clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  %-12s %s\n", $$1, $$2}'

$(VENV)/.installed: requirements.lock pyproject.toml package.json scripts/setup-system.sh
	scripts/setup-system.sh
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip $(QUIET_PIP)
	$(PY) -m pip install -q -r requirements.lock $(QUIET_PIP)
	$(PY) -m pip install -q --no-deps --no-build-isolation -e . $(QUIET_PIP)
	npm ci --no-audit --no-fund --silent
	touch $@

setup: $(VENV)/.installed  ## install system packages, the venv (from the lock file) and npm tools

$(VENV)/.installed-train: $(VENV)/.installed requirements-train.lock
	$(PY) -m pip install -q -r requirements-train.lock $(QUIET_PIP)
	touch $@

setup-train: $(VENV)/.installed-train  ## add the training group (torch CPU wheel, onnx)

$(VENV)-bench/.installed: requirements-bench.lock
	test -x $(VENV)-bench/bin/python || python3 -m venv $(VENV)-bench
	$(VENV)-bench/bin/python -m pip install -q -r requirements-bench.lock $(QUIET_PIP)
	touch $@

setup-bench: $(VENV)-bench/.installed  ## schemathesis and pip-audit, in their own venv (.venv-bench)

audit: setup-bench  ## pip-audit on the lock files (needs PyPI's JSON API or OSV)
	$(VENV)-bench/bin/pip-audit -r requirements.lock -r requirements-train.lock --no-deps --disable-pip

audit-latest:  ## the pins against PyPI's advisories for each project's latest release (where pip-audit cannot ask)
	python3 scripts/audit_latest.py requirements.lock requirements-train.lock --json out/audit.json

demo: setup  ## the main job on the bundled sample, through the service (redis, worker, API on loopback)
	$(VENV)/bin/tmt demo --service --out out/demo

test: setup-train  ## run the test suite (the training smoke tests need torch)
	$(PY) -m pytest -q

lint:  ## ruff on the package and tests
	$(VENV)/bin/ruff check tmt training services api worker export tests

bench: setup-train  ## every benchmark: shapes/s, renders/s, UV, per-model latency, transfer, service load, faults, batch (JSON under out/bench/)
	$(VENV)/bin/tmt bench shapes
	$(VENV)/bin/tmt bench render
	$(VENV)/bin/tmt bench uv
	$(VENV)/bin/tmt bench models
	$(VENV)/bin/tmt bench transfer
	$(VENV)/bin/tmt bench load
	$(VENV)/bin/tmt bench scaling
	$(VENV)/bin/tmt bench api-cost
	$(VENV)/bin/tmt bench faults
	$(VENV)/bin/tmt bench batch
	$(VENV)/bin/tmt bench fuzz

eval: setup-train  ## the paper's evaluation on the held-out benchmark -> docs/results.md, docs/results.json (~15 min)
	$(VENV)/bin/tmt eval

eval-quick: setup-train  ## the same on 2 pairs per category and group (a few minutes), -> out/eval-quick/
	$(VENV)/bin/tmt eval --quick

clean:  ## remove build outputs and caches (not the venv)
	rm -rf out .cache .pytest_cache

# The trained models under models/ were made by exactly these commands (CPU, 2 cores; see models/*.md).
TMT := $(VENV)/bin/tmt
data/chair/split.json: ; $(TMT) data build --category chair --shapes 900 --views 3 --seed 101 --out data/chair
data/table/split.json: ; $(TMT) data build --category table --shapes 600 --views 3 --seed 202 --out data/table
data/bed/split.json: ; $(TMT) data build --category bed --shapes 300 --views 4 --seed 303 --out data/bed
data/pairs-chair/split.json: ; $(TMT) data pairs --category chair --pairs 800 --seed 11 --out data/pairs-chair
data/pairs-table/split.json: ; $(TMT) data pairs --category table --pairs 400 --seed 12 --out data/pairs-table
data/pairs-bed/split.json: ; $(TMT) data pairs --category bed --pairs 300 --seed 13 --out data/pairs-bed
WORLD := data/chair/split.json data/table/split.json data/bed/split.json
# The same shapes, views and materials rendered at 512 px: the material head reads texture there (docs/ablations.md).
data512/chair/split.json: ; $(TMT) data build --category chair --shapes 900 --views 3 --seed 101 --size 512 --out data512/chair
data512/table/split.json: ; $(TMT) data build --category table --shapes 600 --views 3 --seed 202 --size 512 --out data512/table
data512/bed/split.json: ; $(TMT) data build --category bed --shapes 300 --views 4 --seed 303 --size 512 --out data512/bed
WORLD512 := data512/chair/split.json data512/table/split.json data512/bed/split.json

models-pose: setup-train $(WORLD)  ## retrain and export the camera pose network (a head on the material network's pretrained backbone)
	$(PY) -m training.pose.on_backbone --data data/chair data/table data/bed --out runs/pose-backbone --export models/pose.onnx

models-labeller: setup-train  ## the part labeller: labels and category of unlabelled parts from their geometry (generated shapes, ~6 min)
	$(PY) -m training.labeller --shapes 2000 --val-shapes 300 --epochs 40 --out runs/labeller --export models/part_labeller.onnx

models-object-mask: setup-train $(WORLD)  ## the learned object mask: renders set into drawn rooms (~60 min)
	$(PY) -m training.object_mask --train 16000 --val 500 --epochs 10 --out runs/object_mask --export models/object_mask.onnx

models-material: setup-train $(WORLD) $(WORLD512)  ## the material network: pretrained backbone, Settings 1-3 heads at the 512 px frame, colour rule (Setting 3 ships); the 256 px run is the projection predictor's base (~2 h)
	$(TMT) train material --data data/chair data/table data/bed --out runs/material --steps 6000 --copies 2 --workers 2 --context-noise 0.25 --members 3
	$(TMT) train material --data data512/chair data512/table data512/bed --out runs/material-hr --frame 512 --backbone-size 448 --steps 6000 --copies 2 --workers 2 --context-noise 0.25 --members 3
	$(TMT) export material --run runs/material-hr --setting 3 --out models/material.onnx

models-material-pairs: setup-train  ## the exemplar and projection predictors fine-tuned on translated training pairs with L_c (paper 4.3, Table 2; needs the pipeline's other models and runs/material; ~20 min)
	$(TMT) train material-pairs --run runs/material --out runs/material-pairs --pairs-per-group 60
	$(TMT) export material --run runs/material --checkpoint runs/material-pairs/exemplar/model.pt --out models/material_exemplar.onnx
	$(TMT) export material --run runs/material --checkpoint runs/material-pairs/projection/model.pt --out models/material_projection.onnx

models-translation-%: setup-train data/pairs-%/split.json  ## retrain and export one category's translation network
	$(TMT) train translation --category $* --data data/pairs-$* --out runs/translation-$* --preset cpu --threads 1
	$(TMT) export translation --checkpoint runs/translation-$*/model.pt --out models/translation_$*.onnx

models-segmentation-%: setup-train data/%/split.json  ## retrain and export one category's PhotoShape+ baseline segmentation network
	$(TMT) train segmentation --data data/$* --out runs/segmentation-$* --steps 500 --threads 1
	$(TMT) export segmentation --checkpoint runs/segmentation-$*/model.pt --out models/segmentation_$*.onnx

models-photo-segmentation-%: setup-train data/%/split.json  ## the pipeline's part segmentation of the photo for one category: a decoder on the material backbone's maps (~15 min)
	$(TMT) train photo-segmentation --data data/$* --out runs/photo-segmentation-$* --steps 2500 --copies 3
	$(TMT) export photo-segmentation --checkpoint runs/photo-segmentation-$*/model.pt --out models/photo_segmentation_$*.onnx

ablations: setup-train data/pairs-chair/split.json  ## measure what the simplifications cost -> docs/ablations.md (~20 min; the material rows come from `make models-material`'s run)
	$(PY) -m training.ablations material --run runs/material
	$(PY) -m training.ablations translation --data data/pairs-chair --steps 300

models: models-pose models-labeller models-object-mask models-material models-translation-chair models-translation-table models-translation-bed models-segmentation-chair models-segmentation-table models-segmentation-bed models-photo-segmentation-chair models-photo-segmentation-table models-photo-segmentation-bed  ## retrain every model
	$(MAKE) models-material-pairs  # last: it runs the pipeline with every other model
	$(PY) -m training.cards models
