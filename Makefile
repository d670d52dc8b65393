# The two commands of the README:  make demo   and   make test
BUILD ?= build
JOBS  ?= $(shell nproc)

.PHONY: all setup build demo test clean

all: build

setup:
	@scripts/setup

$(BUILD)/build.ninja: CMakeLists.txt
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null

build: setup $(BUILD)/build.ninja
	@cmake --build $(BUILD) -j $(JOBS)

demo: build
	$(BUILD)/ssvis demo --out out/demo

test: build
	@scripts/fetch-data
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

clean:
	rm -rf $(BUILD) out
