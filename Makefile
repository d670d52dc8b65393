# The two commands of the README:  make demo   and   make test
BUILD ?= build
JOBS  ?= $(shell nproc)

.PHONY: all setup build demo test test-portable clean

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

# The build without AVX2 and without the GL backend (CI runs it too), so the
# generic code paths behind the AVX2 ones are tested as well.
test-portable: setup
	@cmake -S . -B $(BUILD)-portable -G Ninja -DCMAKE_BUILD_TYPE=Release -DSSVIS_AVX2=OFF -DSSVIS_GL=OFF >/dev/null
	@cmake --build $(BUILD)-portable -j $(JOBS) --target ssvis_tests
	@scripts/fetch-data
	$(BUILD)-portable/tests/ssvis_tests --gtest_brief=1

clean:
	rm -rf $(BUILD) $(BUILD)-portable out
