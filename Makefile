# femrad — the two commands a user needs: `make run` and `make test`.
# Everything else (deps, build, bench, format) is here too; see README.md.

BUILD_DIR ?= build
BUILD_TYPE ?= RelWithDebInfo
JOBS ?= 2
# CI builds with warnings as errors.
WERROR ?= $(if $(CI),ON,OFF)

# Debian 12 packages the build and the tests need.
DEB_PACKAGES := cmake g++ make pkg-config clang-format \
	libglm-dev nlohmann-json3-dev libtinyobjloader-dev libeigen3-dev libtbb-dev \
	libcpp-httplib-dev libopenexr-dev libcgal-dev libgmp-dev libpng-dev libembree-dev \
	libopenmpi-dev openmpi-bin \
	libgtest-dev libbenchmark-dev python3-jsonschema \
	python3-venv python3-setuptools python3-pip python3-numpy python3-matplotlib \
	chromium

CMAKE_FLAGS := -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) -DFEMRAD_WERROR=$(WERROR)

.PHONY: all deps web-deps configure build test test-all slow sweep adaptive bench bench-cluster \
	bench-service \
	run format format-check clean

all: build

# Install whatever is missing; apt-get update only when something is.
deps:
	@missing=$$(for p in $(DEB_PACKAGES); do \
	    dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q '^install ok installed$$' \
	      || echo $$p; done); \
	if [ -z "$$missing" ]; then echo "deps: all Debian packages present"; exit 0; fi; \
	echo "deps: missing Debian packages:" $$missing; \
	if [ "$$(id -u)" != 0 ]; then \
	    echo "deps: run 'sudo make deps' (or as root) to install them with apt-get" >&2; \
	    exit 1; fi; \
	export DEBIAN_FRONTEND=noninteractive; \
	apt-get update -q && apt-get install -y -q --no-install-recommends $$missing

# The viewer's npm packages (three.js; playwright-core for the browser test), exactly
# as clients/web/package-lock.json pins them. Never a downloaded browser: the test
# drives Debian's chromium.
web-deps:
	@if ! command -v npm >/dev/null 2>&1; then \
	    echo "web-deps: npm not found: the viewer and its browser test are skipped" >&2; \
	elif [ clients/web/node_modules/.package-lock.json -nt clients/web/package-lock.json ]; then \
	    echo "web-deps: clients/web/node_modules is up to date"; \
	else cd clients/web && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund; \
	fi

configure: deps
	cmake -S . -B $(BUILD_DIR) $(CMAKE_FLAGS)

build: configure
	cmake --build $(BUILD_DIR) -j$(JOBS)

# Every test but the slow sweeps.
test: build web-deps
	cd $(BUILD_DIR) && ctest --output-on-failure --timeout 600 -j$(JOBS) -LE slow

# The slow sweeps alone.
slow: build
	cd $(BUILD_DIR) && ctest --output-on-failure -L slow

# The speed/accuracy sweep (docs/sweep/): every degree, method, mesh density and
# hemicube size on fig1 and cornell, against cached references. Run it on an idle
# machine: its timings are the result.
sweep: build
	/usr/bin/python3 tests/bench/sweep.py --femrad $(BUILD_DIR)/server/femrad \
	    --reference-cache $(BUILD_DIR)/sweep/references --out docs/sweep \
	    --mesh-types uniform,discontinuity $(SWEEP_ARGS)

# Adaptive refinement against the sweep (docs/sweep/adaptive.md): p = 1, 2, 3, both
# weightings, both scenes, against the sweep's cached references. An idle machine too.
adaptive: build
	/usr/bin/python3 tests/bench/adaptive.py --femrad $(BUILD_DIR)/server/femrad \
	    --reference-cache $(BUILD_DIR)/sweep/references --out docs/sweep \
	    --sweep-csv docs/sweep/sweep.csv

bench: build
	$(BUILD_DIR)/tests/bench/femrad_bench
	/usr/bin/python3 tests/bench/cluster_scaling.py --femrad $(BUILD_DIR)/server/femrad

# Strong scaling of one job from 1 to as many MPI processes as cores (docs/cluster.md).
bench-cluster: build
	/usr/bin/python3 tests/bench/cluster_scaling.py --femrad $(BUILD_DIR)/server/femrad

# The job service: overhead over `femrad solve`, and GET throughput under a solve.
bench-service: build
	$(BUILD_DIR)/tests/bench/femrad_service_load $(BUILD_DIR)/server/femrad

# The service, in the foreground, on 127.0.0.1 with its store in ./var (Ctrl-C stops it).
HOST ?= 127.0.0.1
PORT ?= 8080
DATA ?= var
run: build web-deps
	@echo "femrad: post jobs to http://$(HOST):$(PORT)/v1/jobs, e.g."
	@echo "  curl -si -H 'Content-Type: application/json' -d '{\"scene\": \"cornell\"}' http://$(HOST):$(PORT)/v1/jobs"
	@echo "femrad: the viewer is at http://$(HOST):$(PORT)/ ; the API at http://$(HOST):$(PORT)/openapi.json (docs/service.md)"
	exec $(BUILD_DIR)/server/femrad serve --host $(HOST) --port $(PORT) --data $(DATA)

FORMAT_FILES = $$(git ls-files 'engine/*.cpp' 'engine/*.hpp' 'server/*.cpp' \
	'server/*.hpp' 'tests/*.cpp' 'tests/*.hpp')

format:
	clang-format -i $(FORMAT_FILES)

format-check:
	clang-format --dry-run -Werror $(FORMAT_FILES)

clean:
	rm -rf $(BUILD_DIR)
