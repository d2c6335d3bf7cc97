# The Neural A* reproduction (README.md here says what it found). From the repository root:
#   make -C research/neural_astar train    # the paper recipe (gridbench train neural-astar)
#   make -C research/neural_astar select-valid  # the shipped checkpoint: the original's selection
#   make -C research/neural_astar report   # results.json: conformance and the shipped checkpoint
#   make -C research/neural_astar ship     # copy checkpoints/neural-astar-cnn.pt (or SHIP=) into the package
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))../..)
STAMP := $(ROOT)/.venv/.installed
DATA ?= $(ROOT)/../shared/data/planning-datasets
AT_ROOT := cd $(ROOT) &&

.PHONY: train report ship select-valid

$(STAMP): $(ROOT)/pyproject.toml
	$(MAKE) -C $(ROOT) install

train: $(STAMP)
	$(AT_ROOT) .venv/bin/gridbench train neural-astar --suite planning/mazes_032_moore \
		--maps-dir $(DATA)

# The original implementation's protocol: the weights of the epoch with the best Hmean on the
# valid split, scored there on another draw of its starts (the suite's seed + 1); one thread, so
# that it can run beside another training. Resumable (the same command goes on).
select-valid: $(STAMP)
	$(AT_ROOT) .venv/bin/gridbench train neural-astar --suite planning/mazes_032_moore \
		--maps-dir $(DATA) --set select=valid --set threads=1 --no-progress \
		--out checkpoints/na-select-valid/neural-astar-cnn.pt
	mkdir -p $(ROOT)/research/neural_astar/results/select-valid
	$(AT_ROOT) .venv/bin/python research/neural_astar/report.py --maps-dir $(DATA) \
		--ours checkpoints/na-select-valid/neural-astar-cnn.pt --precisions float32 \
		--out research/neural_astar/results/select-valid/results.json
	cp $(ROOT)/checkpoints/na-select-valid/neural-astar-cnn.csv \
		$(ROOT)/research/neural_astar/results/select-valid/

# The shipped checkpoint is the select-valid one: make ship SHIP=checkpoints/na-select-valid/neural-astar-cnn.pt
SHIP ?= checkpoints/neural-astar-cnn.pt
ship: $(STAMP)
	mkdir -p $(ROOT)/planners/neural_astar/shipped
	cp $(ROOT)/$(SHIP) $(ROOT)/$(SHIP:.pt=.csv) $(ROOT)/planners/neural_astar/shipped/

report: $(STAMP)
	$(AT_ROOT) .venv/bin/python research/neural_astar/report.py --maps-dir $(DATA)
