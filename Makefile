# make demo  -- the main job (installs everything first on a fresh Debian 12)
# make test  -- the whole test suite, serially and under mpirun -n 2
PYTHON  := .venv/bin/python
STAMP   := .venv/.fibershell-installed
MPIRUN  := mpirun --allow-run-as-root --oversubscribe -n 2
DEMO_OUT ?= results/draping

.PHONY: demo demo-strip demo-kinematics test test-serial test-mpi bench bench-quick container-test jit-cache install clean

# The flagship: a woven fabric draped over a hemispherical punch, 0/90, on 2 ranks
# (demos/draping/drape.py; docs/draping.md).
demo: $(STAMP)
	$(MPIRUN) $(PYTHON) demos/draping/drape.py --cases 0-90 --out $(DEMO_OUT)

# In-plane fibre bending of a strip (demos/inplane_bending_strip.py).
demo-strip: $(STAMP)
	$(PYTHON) demos/inplane_bending_strip.py --out results/inplane_bending_strip

demo-kinematics: $(STAMP)
	$(PYTHON) demos/expanding_circle.py --out results/expanding_circle

# The serial stage first: its pytest-xdist workers (one more than the cores: a
# worker waiting for a form another compiles leaves its core to the third) compile
# the suite's forms side by side into the cold JIT cache; the MPI stage then finds
# them.  The suite's kernels are compiled at -O1: 13% less compile, the same results.
test: test-serial test-mpi
TEST_ENV := FIBERSHELL_JIT_CFLAGS="-O1 -g0"
XDIST_WORKERS ?= $(shell echo $$(( $$(nproc) + 1 )))

# Rank 0 reports; rank 1's report goes to results/pytest-rank1.log (a failure
# on either rank fails the run).
test-mpi: $(STAMP)
	@mkdir -p results
	$(TEST_ENV) $(MPIRUN) sh -c 'if [ "$${OMPI_COMM_WORLD_RANK:-0}" = 0 ]; then exec $(PYTHON) -m pytest -q --color=no; \
	  else exec $(PYTHON) -m pytest -q --color=no > results/pytest-rank1.log 2>&1; fi'

# Tests that share a module fixture stay on one worker (xdist_group, --dist loadgroup).
test-serial: $(STAMP)
	$(TEST_ENV) $(PYTHON) -m pytest -n $(XDIST_WORKERS) --dist loadgroup

# The long studies, not tests: accuracy against time, the cost of a Newton iteration,
# scaling against dofs (JSON, plots and tables; docs/accuracy.md, docs/cost.md,
# docs/scaling.md). Hours in full; bench-quick is their small variant (minutes).
bench: $(STAMP)
	$(PYTHON) -m fenics_fibershell.cli bench accuracy --out results/bench-accuracy
	$(PYTHON) -m fenics_fibershell.cli bench cost --out results/bench-cost
	$(PYTHON) -m fenics_fibershell.cli bench scale --out results/bench-scale

bench-quick: $(STAMP)
	$(PYTHON) -m fenics_fibershell.cli bench accuracy --quick --out results/bench-accuracy-quick
	$(PYTHON) -m fenics_fibershell.cli bench cost --quick --out results/bench-cost-quick
	$(PYTHON) -m fenics_fibershell.cli bench scale --quick --out results/bench-scale-quick

# Build the Dockerfile and run the README's container lines with podman (scripts/container-test.sh).
container-test: $(STAMP)
	bash scripts/container-test.sh

# Fill the JIT cache with the forms of the demo and the benchmarks (the image build runs it).
jit-cache: $(STAMP)
	$(PYTHON) demos/draping/drape.py --quick --out /tmp/fibershell-jit-cache > /dev/null
	$(PYTHON) demos/inplane_bending_strip.py --out /tmp/fibershell-jit-cache > /dev/null
	$(PYTHON) -m fenics_fibershell.cli verify > /dev/null
	rm -rf /tmp/fibershell-jit-cache

install: $(STAMP)

$(STAMP): scripts/install.sh pyproject.toml
	bash scripts/install.sh
	@touch $@

clean:
	rm -rf .venv results
