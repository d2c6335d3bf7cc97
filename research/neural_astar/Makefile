# The Neural A* reproduction (README.md here says what it found). From the repository root:
#   make -C research/neural_astar train    # the shipped checkpoint (gridbench train neural-astar)
#   make -C research/neural_astar report   # results.json: conformance and our checkpoint
#   make -C research/neural_astar ship     # copy checkpoints/neural-astar-cnn.pt into the package
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))../..)
STAMP := $(ROOT)/.venv/.installed
DATA ?= $(ROOT)/../shared/data/planning-datasets
AT_ROOT := cd $(ROOT) &&

.PHONY: train report ship

$(STAMP): $(ROOT)/pyproject.toml
	$(MAKE) -C $(ROOT) install

train: $(STAMP)
	$(AT_ROOT) .venv/bin/gridbench train neural-astar --suite planning/mazes_032_moore \
		--maps-dir $(DATA)

ship: $(STAMP)
	mkdir -p $(ROOT)/planners/neural_astar/shipped
	cp $(ROOT)/checkpoints/neural-astar-cnn.pt $(ROOT)/checkpoints/neural-astar-cnn.csv \
		$(ROOT)/planners/neural_astar/shipped/

report: $(STAMP)
	$(AT_ROOT) .venv/bin/python research/neural_astar/report.py --maps-dir $(DATA)
