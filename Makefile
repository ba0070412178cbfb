# Quick start:  make demo         train on the embedded data, synthesize a held-out take, bake it
#               make test         every core test once and the add-on's tests on bpy 5.3.1
#               make test-matrix  the add-on's tests on every supported Blender (use make -k)
#               make test-slow    the slow tier: the whole demo, default-size fits, the
#                                 wheels and the extension, training child processes, Dask
# Each target creates the virtual environments it needs on first use; nothing else needs
# installing but Python 3.11 and, for bpy 5.2 and 5.3, Python 3.13.
#
# One environment per supported Blender module (bpy from PyPI), each with the numpy that
# Blender ships, since the add-on runs on Blender's own numpy:
#   .venv        bpy 5.0.1   Python 3.11  numpy 1.26.4
#   .venv-bpy45  bpy 4.5.18  Python 3.11  numpy 1.26.4  (the newest 4.5 LTS on PyPI)
#   .venv-bpy42  bpy 4.2.23  Python 3.11  numpy 1.24.3
#   .venv-bpy52  bpy 5.2.6   Python 3.13  numpy 2.3.4   (the newest 5.2 LTS on PyPI)
#   .venv-bpy53  bpy 5.3.1   Python 3.13  numpy 2.3.4
# Sources of the numpy versions (checked December 2026): Blender's library versions,
# build_files/build_environment/cmake/versions.cmake (NUMPY_VERSION 1.24.3 beside Python
# 3.11.9 for 4.2; 1.26.4 beside Python 3.11.13 for 4.5 and 5.0; 2.3.4 beside Python 3.13 and
# cattrs for 5.x), which says the bpy wheel's numpy requirement follows it; and the wheels'
# Requires-Dist: bpy 4.5.18 and 5.0.1 "numpy<2.0,>=1.26", bpy 5.2.6 and 5.3.1
# "numpy<3.0,>=2.2" (bpy 4.2.23 states no bound). A user report of Blender 4.2 seeing numpy
# 1.24.3 against scipy's ">=1.25.2" agrees. pip picks the scipy and scikit-learn releases that
# run on each pin (scipy 1.15 on numpy 1.24).
PYTHON ?= python3
VENV ?= .venv
VENV45 ?= .venv-bpy45
VENV42 ?= .venv-bpy42
VENV52 ?= .venv-bpy52
VENV53 ?= .venv-bpy53
PIP_FLAGS ?= --disable-pip-version-check -q
# pytest-xdist workers of the test targets (the tests are parallel-safe: temporary folders
# only); each module runs in one worker, in order, so its module fixtures are built once.
JOBS ?= 2
PYTEST = -m pytest -p no:cacheprovider -n $(JOBS) --dist loadfile

# Python 3.13 for bpy 5.2 and 5.3: PYTHON313=/path/to/python3.13 overrides the search of PATH
# (a pyenv shim counts only where it runs), pyenv's versions and ~/.pyenv/versions.
ifeq ($(origin PYTHON313), undefined)
PYTHON313 := $(shell for p in python3.13 \
	$$(pyenv root 2>/dev/null)/versions/3.13*/bin/python3.13 \
	$$HOME/.pyenv/versions/3.13*/bin/python3.13; do \
	"$$p" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 13))' 2>/dev/null \
	&& { command -v "$$p"; break; }; done)
endif
NEED_PYTHON313 = @test -n "$(PYTHON313)" || { echo "error: bpy 5.2 and 5.3 need Python 3.13, \
	not found on PATH or under pyenv: install it (pyenv install 3.13, or your system's \
	python3.13 package) or give its path: make PYTHON313=/path/to/python3.13 ..." >&2; exit 2; }

.PHONY: demo install test test-matrix test-slow test-bpy42 test-bpy45 test-bpy50 test-bpy52 \
	test-bpy53 test-core-numpy1 clean

# $(call make_venv,VENV,PYTHON,BPY,NUMPY): an environment with bpy, the project (editable, with
# its test and cluster extras) and Blender's numpy; made again when pyproject.toml changes.
define make_venv
	$(2) -m venv $(1)
	$(1)/bin/pip install $(PIP_FLAGS) "bpy==$(3)" "numpy==$(4)"
	$(1)/bin/pip install $(PIP_FLAGS) -e ".[test,cluster]" "numpy==$(4)"
	$(1)/bin/python -c "import numpy, sys; sys.exit(numpy.__version__ != '$(4)')"
	touch $(1)/.installed
endef

$(VENV)/.installed: pyproject.toml
	$(call make_venv,$(VENV),$(PYTHON),5.0.1,1.26.4)

$(VENV45)/.installed: pyproject.toml
	$(call make_venv,$(VENV45),$(PYTHON),4.5.18,1.26.4)

$(VENV42)/.installed: pyproject.toml
	$(call make_venv,$(VENV42),$(PYTHON),4.2.23,1.24.3)

$(VENV52)/.installed: pyproject.toml
	$(NEED_PYTHON313)
	$(call make_venv,$(VENV52),$(PYTHON313),5.2.6,2.3.4)

$(VENV53)/.installed: pyproject.toml
	$(NEED_PYTHON313)
	$(call make_venv,$(VENV53),$(PYTHON313),5.3.1,2.3.4)

install: $(VENV)/.installed

# The demo's .blend is written by bpy 4.2.23, the oldest supported Blender: Blender 5.0 writes a
# new file header (BLENDER17-01v0500) that 4.2 to 4.4 cannot read, while a file of 4.2 opens in
# every Blender from 4.2 on.
demo: $(VENV)/.installed $(VENV42)/.installed
	$(VENV)/bin/python -m mocap_core demo --out out --force
	$(VENV42)/bin/python scripts/batch_synthesize.py --empty-scene --model out/demo_model.npz \
		--sensors out/demo_sensors.csv --action demo_take --create-armature \
		--armature Synthesized --captured out/demo_captured.bvh --output out/demo.blend

# The README's test command: every test but the slow ones, once, on the newest Blender module
# (Python 3.13, numpy 2): the core tests and the add-on's.
test: $(VENV53)/.installed
	$(VENV53)/bin/python $(PYTEST) -m "not slow"

# The add-on's tests on every supported Blender module, and the core's tests once on numpy 1
# (Python 3.11): `make -k test-matrix` runs every one even when one fails.
test-matrix: test-bpy42 test-bpy45 test-bpy50 test-bpy52 test-bpy53 test-core-numpy1

test-bpy42: $(VENV42)/.installed
	$(VENV42)/bin/python $(PYTEST) -m "bpy and not slow"

test-bpy45: $(VENV45)/.installed
	$(VENV45)/bin/python $(PYTEST) -m "bpy and not slow"

test-bpy50: $(VENV)/.installed
	$(VENV)/bin/python $(PYTEST) -m "bpy and not slow"

test-bpy52: $(VENV52)/.installed
	$(VENV52)/bin/python $(PYTEST) -m "bpy and not slow"

test-bpy53: $(VENV53)/.installed
	$(VENV53)/bin/python $(PYTEST) -m "bpy and not slow"

test-core-numpy1: $(VENV)/.installed
	$(VENV)/bin/python $(PYTEST) -m "not bpy and not slow"

# The slow tier, on Python 3.11 and numpy 1.26 with bpy 5.0.1 (make test covers 3.13 and 2.x).
test-slow: $(VENV)/.installed
	$(VENV)/bin/python $(PYTEST) -m slow

clean:
	rm -rf $(VENV) $(VENV45) $(VENV42) $(VENV52) $(VENV53) out
