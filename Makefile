# hhr: the two commands are `make demo` and `make test`; both set up the machine
# themselves (Debian packages, .venv, CMake build) the first time.
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
BUILD := build
RIG   ?= drawing

.PHONY: setup build test demo spy clean study-sim procman eskf-trace
.DEFAULT_GOAL := help

help:
	@echo "make demo         run the main job on the simulated rig (RIG=$(RIG))"
	@echo "make test         run every unit and integration test"
	@echo "make setup|build  set up the machine / build C, C++ and message bindings"
	@echo "make bench-NAME   run bench/NAME (see bench/README.md)"
	@echo "make spy          lcm-spy with the hhr types"
	@echo "make eskf-trace   rewrite the estimator's committed change-indication trace (commit the diff)"
	@echo "make procman      build procman's sheriff and deputy (pinned commit; PROCMAN_SRC=tarball|dir offline)"
	@echo "make study-sim STUDY=compliance|spray-assistance|drawing-control   a user study with simulated participants + report"

setup: .stamps/setup
.stamps/setup: tools/setup.sh tools/apt-packages.txt py_modules/pyproject.toml py_modules/requirements.lock
	tools/setup.sh
	@mkdir -p .stamps && touch $@

build: setup
	@lcm_dir=$$($(PY) -c 'import lcm, pathlib; print(pathlib.Path(lcm.__file__).parents[1] / "lib/lcm/cmake")'); \
	  [ -f $(BUILD)/build.ninja ] || cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release -Dlcm_DIR=$$lcm_dir >/dev/null
	cmake --build $(BUILD) -- -j2
	py_modules/hhr/viewer/web/build.sh $(BUILD)
	@$(MAKE) --no-print-directory .stamps/hhr_mcap

# hhr log export's MCAP writer (Rust, the official mcap crate); skipped with a note where there is no cargo
.stamps/hhr_mcap: rust_modules/hhr_mcap/Cargo.toml rust_modules/hhr_mcap/Cargo.lock \
                  rust_modules/hhr_mcap/pyproject.toml $(wildcard rust_modules/hhr_mcap/src/*.rs) .stamps/setup
	tools/build-hhr-mcap.sh $(BUILD)

test: build
	tools/run-tests.sh

demo: build
	$(VENV)/bin/hhr demo $(RIG)

study-sim: build
	@[ -n "$(STUDY)" ] || { echo "make study-sim: say which, e.g. STUDY=compliance (see config/studies/)" >&2; exit 2; }
	$(VENV)/bin/hhr study sim $(STUDY)

# rewrite the estimator's committed change-indication trace (tools/eskf-trace.sh)
eskf-trace: build
	tools/eskf-trace.sh

# procman's real sheriff and deputy, for rigs across hosts (docs/rigs.md)
procman: build
	tools/build-procman.sh

bench-%: build
	bench/run $*

spy: build
	@jar=$$(ls $(BUILD)/java/hhr_lcmtypes.jar); PATH=$(VENV)/bin:$$PATH CLASSPATH=$$jar $(VENV)/bin/lcm-spy

clean:
	rm -rf $(BUILD) .stamps
