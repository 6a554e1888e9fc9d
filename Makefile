# Two commands: `make demo` and `make test`. Each creates .venv when it is missing or older than
# pyproject.toml or constraints.txt, installs binpick with its test extras at the pinned versions, then runs.
PYTHON ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: demo test lint venv clean sysdeps figures evaluation

# System packages: Debian's LLVM 19 lets Mitsuba use its faster llvm variant (binpick falls back to
# scalar_rgb without it); Chromium checks the HTML report in a headless browser.
SYSPKGS := libllvm19 chromium
sysdeps:
	@missing=""; for p in $(SYSPKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    echo "installing system packages:$$missing"; \
	    apt-get install -y -q $$missing >/dev/null 2>&1 || (apt-get update -q >/dev/null 2>&1 && apt-get install -y -q $$missing >/dev/null) \
	      || echo "make: could not install$$missing; binpick still works (scalar rendering, no browser check)"; \
	  else echo "make: missing system packages$$missing (apt-get install -y$$missing as root); binpick still works without them"; fi; \
	fi

$(STAMP): pyproject.toml constraints.txt
	@$(MAKE) --no-print-directory sysdeps
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "make: $(PYTHON) not found; install Python 3.11 or run 'make PYTHON=python3 ...'"; exit 1; }
	@[ -x $(VENV)/bin/python ] || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -c constraints.txt -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/binpick demo

test: $(STAMP)
	$(VENV)/bin/ruff check src tests
	$(VENV)/bin/python -m pytest -n 2 -q

# The README's pictures, from a demo run.
figures: demo
	$(VENV)/bin/python docs/make_figures.py

# docs/EVALUATION.md: strategies compared over simulated piles, picks executed in MuJoCo (Dask), and bins
# cleared on development ranges (7100..., 7200..., 7700...) and fresh ones (tori 7900..., cylinders 7300... and 7800...).
# The page is written from the eval/ folders and the notes in docs/evaluation/ only; the runs resume.
EVAL_SCENES ?= 30
EVAL_BINS ?= $(shell [ $(EVAL_SCENES) -lt 20 ] && echo $(EVAL_SCENES) || echo 20)
EVAL_CAL_SCENES ?= $(shell [ $(EVAL_SCENES) -lt 50 ] && echo $(EVAL_SCENES) || echo 50)
EVAL_CYLINDER_BINS ?= $(shell [ $(EVAL_SCENES) -lt 10 ] && echo $(EVAL_SCENES) || echo 10)
EVAL_PROJECTOR_SCENES ?= $(shell [ $(EVAL_SCENES) -lt 40 ] && echo $(EVAL_SCENES) || echo 40)
EVAL_DIRS := eval/piles10 eval/piles10-paper eval/cal-tori50 eval/projector-random eval/projector-random-rounds eval/projector-dots eval/projector-speckle eval/rig-realistic eval/catalogue-bracket eval/catalogue-gear eval/catalogue-bushing eval/catalogue-tee eval/catalogue-nut eval/catalogue-shaft eval/catalogue-mixed eval/catalogue-mixed-100 eval/clear-tori-dev eval/clear-tori-fresh eval/clear-cylinders-fresh eval/clear-tori-7700 eval/clear-tori-7900 eval/clear-cylinders-7800
evaluation: $(STAMP)
	$(VENV)/bin/binpick eval --scenes $(EVAL_SCENES) --objects 10 --strategy simple,ring2d,ring3d --out eval/piles10
	$(VENV)/bin/binpick eval --scenes $(EVAL_SCENES) --objects 10 --strategy simple,ring2d,ring3d --set segment.max_targets=1 --set segment.stereo_normals=false --out eval/piles10-paper
	$(VENV)/bin/binpick eval --scenes $(EVAL_CAL_SCENES) --objects 10 --strategy ring3d --calibrated --first-seed 7400 --out eval/cal-tori50
	for p in random dots speckle; do $(VENV)/bin/binpick eval --scenes $(EVAL_PROJECTOR_SCENES) --objects 10 --strategy ring3d --set rig.projector=$$p --set stereo.matcher=semiglobal --out eval/projector-$$p || exit 1; done
	$(VENV)/bin/binpick eval --scenes $(EVAL_PROJECTOR_SCENES) --objects 10 --strategy ring3d --set rig.projector=random --set stereo.matcher=full --out eval/projector-random-rounds
	$(VENV)/bin/binpick eval --scenes $(EVAL_PROJECTOR_SCENES) --objects 10 --strategy ring3d --set rig.preset=realistic --out eval/rig-realistic
	for m in bracket gear bushing tee nut shaft; do $(VENV)/bin/binpick eval --scenes $(EVAL_PROJECTOR_SCENES) --objects 10 --strategy antipodal --model $$m --out eval/catalogue-$$m || exit 1; done
	$(VENV)/bin/binpick eval --scenes $(EVAL_PROJECTOR_SCENES) --objects 10 --strategy antipodal --model bracket,nut,bushing --out eval/catalogue-mixed
	$(VENV)/bin/binpick eval --scenes $(EVAL_PROJECTOR_SCENES) --objects 10 --strategy antipodal --model bracket,nut,bushing --first-seed 100 --out eval/catalogue-mixed-100
	$(VENV)/bin/binpick eval --clear --scenes $(EVAL_BINS) --objects 10 --strategy ring3d --first-seed 7100 --out eval/clear-tori-dev
	$(VENV)/bin/binpick eval --clear --scenes $(EVAL_BINS) --objects 10 --strategy ring3d --first-seed 7200 --out eval/clear-tori-fresh
	$(VENV)/bin/binpick eval --clear --scenes $(EVAL_CYLINDER_BINS) --objects 10 --model cylinder --strategy antipodal --first-seed 7300 --out eval/clear-cylinders-fresh
	$(VENV)/bin/binpick eval --clear --scenes $(EVAL_BINS) --objects 10 --strategy ring3d --set segment.fallback_area=0.25 --set attitude.fallback_fit_cost=0 --first-seed 7700 --out eval/clear-tori-7700
	$(VENV)/bin/binpick eval --clear --scenes $(EVAL_BINS) --objects 10 --strategy ring3d --first-seed 7900 --out eval/clear-tori-7900
	$(VENV)/bin/binpick eval --clear --scenes $(EVAL_CYLINDER_BINS) --objects 10 --model cylinder --strategy antipodal --first-seed 7800 --out eval/clear-cylinders-7800
	$(VENV)/bin/python docs/make_evaluation.py $(EVAL_DIRS) > docs/EVALUATION.md.tmp
	mv docs/EVALUATION.md.tmp docs/EVALUATION.md

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache binpick-demo
