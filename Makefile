# The two commands of the README's Quickstart. Each sets everything up (a .venv with the package
# and all its extras) and then does its job. Needs only Python >= 3.11 and make.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench lint install clean leaderboard paper-table3 train-paper paper-loop fast-loop pn-dqn-seed1-2000k fast-30 \
	precision-bf16 precision-bf16-1200k ratio-2 ratio-2-lr ratio-2-lr35 envs-48-bf16 fast-48 fast-48-seed1

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[all,dev]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/gridbench run suites/random_8x8.yaml --planners all

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m pytest tests/benchmarks --benchmark-only

# The reference leaderboard in leaderboard/: every available planner on every shipped suite, run
# from scratch into a fresh database (build/leaderboard.sqlite, kept for auditing), then rendered.
# Serial by default so that planning times are not disturbed; `make leaderboard WORKERS=4` for more.
WORKERS ?= 1
LEADERBOARD_DB := build/leaderboard.sqlite

leaderboard: $(STAMP)
	mkdir -p build
	rm -f $(LEADERBOARD_DB) $(LEADERBOARD_DB)-wal $(LEADERBOARD_DB)-shm
	for suite in suites/*.yaml; do \
		$(BIN)/gridbench run $$suite --planners all --workers $(WORKERS) --no-progress \
			--db $(LEADERBOARD_DB) || exit 1; \
	done
	$(BIN)/gridbench leaderboard --db $(LEADERBOARD_DB) --out leaderboard

# The paper's Table 3 beside ours (leaderboard/paper-table3.md and its plots), from the shipped
# checkpoints, the seed study and the budget study. `make train-paper` remakes all three from
# scratch: about 8 h on two CPU cores (two trainings at a time, one thread each), estimated from
# the measured speed of each part; not yet run end to end in this form.
paper-table3: $(STAMP)
	$(BIN)/python -m planners.dqn.report table

TRAIN_SET := --set threads=1 --set eval_every=100000 --no-progress
HASH_5 := cb769bfe2ee7
HASH_8 := f26119edf982
# The budget study: seed 0 of each 8x8 model, continued from the seed study's 400 000 steps
# and kept at each of these totals (a run continued to a larger budget is bit-identical to one
# trained with that budget at once). The shipped 8x8 checkpoints are the 1 200 000-step ones.
STAGES := 400000 800000 1200000
STAGES_pn-dqn := $(STAGES) 1600000 2000000
SHIP_8 := 1200000

train-paper: $(STAMP)
	$(BIN)/gridbench train dqn,p-dqn,n-dqn,pn-dqn --suite suites/random_5x5.yaml \
		--steps 300000 $(TRAIN_SET) --set eval_every=50000
	$(BIN)/gridbench train dqn,p-dqn,n-dqn,pn-dqn --suite suites/random_8x8.yaml \
		--seeds 0,1,2 --steps 400000 $(TRAIN_SET)
	$(BIN)/python -m planners.dqn.report seeds checkpoints/*-grid-$(HASH_8)*.pt
	$(MAKE) -j2 stages-pn-dqn stages-dqn stages-p-dqn stages-n-dqn pn-dqn-seed1-2000k
	$(BIN)/python -m planners.dqn.report ship checkpoints/*-grid-$(HASH_5).pt \
		checkpoints/stages/$(SHIP_8)/*-grid-$(HASH_8).pt
	$(MAKE) -j2 pn-dqn-beyond-0 pn-dqn-beyond-1
	$(BIN)/python -m planners.dqn.report budget checkpoints/stages/*/*-grid-$(HASH_8).pt \
		checkpoints/pn-dqn-grid-$(HASH_8)-seed1.pt checkpoints/seed1-2000k/*.pt \
		checkpoints/beyond/*/*.pt
	$(MAKE) -j2 select-pn-dqn-0 select-pn-dqn-1
	$(BIN)/python -m planners.dqn.report select checkpoints/select/*.pt \
		checkpoints/select/last/*.pt
	$(MAKE) -j2 $(addprefix target-bn-,$(TARGET_BN_RUNS))
	$(BIN)/python -m planners.dqn.report seeds checkpoints/target-bn/*.pt \
		--out leaderboard/dqn-target-bn.json
	$(MAKE) -j2 $(addprefix lr-decay-,$(LR_DECAY_STEPS))
	$(BIN)/python -m planners.dqn.report seeds checkpoints/lr-linear/*.pt \
		--out leaderboard/dqn-lr-decay.json
	$(MAKE) -j2 paper-loop fast-loop
	$(BIN)/python -m planners.dqn.report budget checkpoints/paper-loop/*/pn-dqn-*.pt \
		--out leaderboard/dqn-paper-loop.json
	$(MAKE) fast-30
	$(BIN)/python -m planners.dqn.report budget checkpoints/fast-30/*.pt \
		--out leaderboard/dqn-fast-30.json
	$(MAKE) -j2 precision-bf16 ratio-2
	$(BIN)/python -m planners.dqn.report seeds checkpoints/bf16/*.pt --out leaderboard/dqn-bf16.json
	$(MAKE) precision-bf16-1200k
	$(BIN)/python -m planners.dqn.report budget checkpoints/bf16-2t/*.pt \
		--out leaderboard/dqn-bf16.json
	$(BIN)/python -m planners.dqn.report seeds checkpoints/ratio-2/*.pt \
		--out leaderboard/dqn-ratio-2.json
	$(MAKE) ratio-2-lr
	$(BIN)/python -m planners.dqn.report seeds checkpoints/ratio-2-lr/*.pt \
		--out leaderboard/dqn-fast-30.json
	$(MAKE) -j2 ratio-2-lr35 envs-48-bf16
	$(BIN)/python -m planners.dqn.report runs checkpoints/ratio-2-lr35/*.pt \
		checkpoints/envs-48-bf16/*.pt --out leaderboard/dqn-between.json
	$(MAKE) fast-48 fast-48-seed1
	$(BIN)/python -m planners.dqn.report runs checkpoints/fast-48/*-$(HASH_8).pt \
		--out leaderboard/dqn-fast-30.json
	$(BIN)/python -m planners.dqn.report runs checkpoints/fast-48/*-seed1.pt \
		--out leaderboard/dqn-fast-seed1.json
	$(BIN)/python -m planners.dqn.report table

# The paper-exact loop against the default on 5x5 (PN-DQN, seed 0): the same number of steps,
# then the default continued to 600 000 and 1 400 000 steps (about the paper-exact run's wall
# time), each budget kept in its own folder.
paper-loop: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_5x5.yaml --paper --steps 150000 \
		--set threads=1 --no-progress --out checkpoints/paper-loop/paper/pn-dqn-paper.pt

fast-loop: $(STAMP)
	for steps in 150000 600000 1400000; do \
		$(BIN)/gridbench train pn-dqn --suite suites/random_5x5.yaml --steps $$steps \
			--set threads=1 --no-progress --out checkpoints/paper-loop/pn-dqn-fast.pt || exit 1; \
		mkdir -p checkpoints/paper-loop/fast-$$steps; \
		cp checkpoints/paper-loop/pn-dqn-fast.pt checkpoints/paper-loop/pn-dqn-fast.csv \
			checkpoints/paper-loop/fast-$$steps/ || exit 1; \
	done

# PN-DQN 8x8 with the learning rate falling linearly to 0: its schedule depends on the budget,
# so each budget is a run of its own.
LR_DECAY_STEPS := 1200000 2000000
lr-decay-%: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps $* \
		$(TRAIN_SET) --set eval_every=50000 --set lr_decay=linear \
		--out checkpoints/lr-linear/pn-dqn-$*.pt

# A second PN-DQN seed at the paper's budget, continued from the seed study's 400 000 steps
# (whose checkpoint stays where it is).
pn-dqn-seed1-2000k: $(STAMP)
	mkdir -p checkpoints/seed1-2000k
	cp checkpoints/pn-dqn-grid-$(HASH_8)-seed1.state checkpoints/seed1-2000k/
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --seed 1 --steps 2000000 \
		$(TRAIN_SET) --out checkpoints/seed1-2000k/pn-dqn-grid-$(HASH_8)-seed1.pt

# PN-DQN beyond the paper's budget: seeds 0 and 1 continued from their 2 000 000-step states
# (the budget study's and the second seed's) and kept at each of these totals in
# checkpoints/beyond/<steps>/.
BEYOND_STEPS := 2400000 2800000 3200000
beyond_suffix = $(if $(filter 0,$1),,-seed$1)
beyond_from_0 := checkpoints/pn-dqn-grid-$(HASH_8).state
beyond_from_1 := checkpoints/seed1-2000k/pn-dqn-grid-$(HASH_8)-seed1.state
pn-dqn-beyond-%: $(STAMP)
	mkdir -p checkpoints/beyond
	cp $(beyond_from_$*) checkpoints/beyond/
	for steps in $(BEYOND_STEPS); do \
		$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --seed $* --steps $$steps \
			$(TRAIN_SET) --out checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt \
			|| exit 1; \
		mkdir -p checkpoints/beyond/$$steps; \
		cp checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt \
			checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).csv \
			checkpoints/beyond/$$steps/ || exit 1; \
	done

# The same two runs continued 800 000 steps further with select=best (the checkpoint keeps the
# weights that scored best on validation scenarios), then their last weights written beside
# (checkpoints/select/last/): select-pn-dqn-<seed>.
SELECT_STEPS_0 := 4000000
SELECT_STEPS_1 := 3600000
select-pn-dqn-%: $(STAMP)
	mkdir -p checkpoints/select/last
	cp checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).state checkpoints/select/
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --seed $* \
		--steps $(SELECT_STEPS_$*) $(TRAIN_SET) --set eval_every=50000 --set select=best \
		--out checkpoints/select/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt
	cp checkpoints/select/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).state \
		checkpoints/select/last/
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --seed $* \
		--steps $(SELECT_STEPS_$*) $(TRAIN_SET) --set eval_every=50000 --set select=last \
		--out checkpoints/select/last/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt

# One PN-DQN 8x8 run at the paper's 2.0 M steps given both cores, with half the default's replay
# ratio (64 environments, 2 replayed samples per step) and bfloat16 arithmetic: the speed target.
fast-30: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		--set num_envs=64 --set precision=bfloat16 --set threads=2 --set eval_every=100000 \
		--no-progress --out checkpoints/fast-30/pn-dqn-grid-$(HASH_8).pt

# Its two changes one at a time, one thread each: bfloat16 alone (PN-DQN 8x8 seed 0, 400 000
# steps) and the halved replay ratio alone (1 200 000 steps), each beside the default run of
# the same seed and budget.
precision-bf16: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 400000 $(TRAIN_SET) \
		--set eval_every=50000 --set precision=bfloat16 \
		--out checkpoints/bf16/pn-dqn-grid-$(HASH_8).pt

# bfloat16 at the default replay ratio given both cores, 1 200 000 steps (its speed there).
precision-bf16-1200k: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 1200000 \
		--set precision=bfloat16 --set threads=2 --set eval_every=100000 --no-progress \
		--out checkpoints/bf16-2t/pn-dqn-grid-$(HASH_8).pt

ratio-2: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 1200000 $(TRAIN_SET) \
		--set num_envs=64 --out checkpoints/ratio-2/pn-dqn-grid-$(HASH_8).pt

# Half the replay ratio with a larger step size to make up for the halved number of updates:
# lr 5e-4 given both cores (timed: the loop of every half-ratio float32 run), then lr 3.5e-4
# and, between the two ratios, 48 environments (2.67 replayed samples per step) in bfloat16,
# those two one thread each (PN-DQN 8x8 seed 0, 2.0 M steps).
ratio-2-lr: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		--set num_envs=64 --set lr=5e-4 --set threads=2 --set eval_every=100000 \
		--no-progress --out checkpoints/ratio-2-lr/pn-dqn-grid-$(HASH_8).pt

ratio-2-lr35: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 $(TRAIN_SET) \
		--set num_envs=64 --set lr=3.5e-4 --out checkpoints/ratio-2-lr35/pn-dqn-grid-$(HASH_8).pt

envs-48-bf16: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 $(TRAIN_SET) \
		--set num_envs=48 --set precision=bfloat16 \
		--out checkpoints/envs-48-bf16/pn-dqn-grid-$(HASH_8).pt

# 48 environments in bfloat16 given both cores: its speed, and a second run of it (seed 0);
# fast-48-seed1: the same with seed 1, beside the default's seed 1.
fast-48: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		--set num_envs=48 --set precision=bfloat16 --set threads=2 --set eval_every=100000 \
		--no-progress --out checkpoints/fast-48/pn-dqn-grid-$(HASH_8).pt

fast-48-seed1: $(STAMP)
	$(BIN)/gridbench train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 --seed 1 \
		--set num_envs=48 --set precision=bfloat16 --set threads=2 --set eval_every=100000 \
		--no-progress --out checkpoints/fast-48/pn-dqn-grid-$(HASH_8)-seed1.pt

# Seed-study runs that diverged (TD loss 40-347), retrained with the target network
# normalising with the batch's statistics: target-bn-<model>-<seed>.
TARGET_BN_RUNS := n-dqn-0 n-dqn-2 dqn-1 p-dqn-1 pn-dqn-0
tb_seed = $(lastword $(subst -, ,$1))
tb_model = $(patsubst %-$(call tb_seed,$1),%,$1)
target-bn-%: $(STAMP)
	$(BIN)/gridbench train $(call tb_model,$*) --suite suites/random_8x8.yaml --steps 400000 \
		--seed $(call tb_seed,$*) $(TRAIN_SET) --set eval_every=50000 --set target_bn=batch \
		--out checkpoints/target-bn/$(call tb_model,$*)-grid-$(HASH_8)$(if $(filter 0,$(call tb_seed,$*)),,-seed$(call tb_seed,$*)).pt

stages-%: $(STAMP)
	for steps in $(or $(STAGES_$*),$(STAGES)); do \
		$(BIN)/gridbench train $* --suite suites/random_8x8.yaml --steps $$steps \
			$(TRAIN_SET) || exit 1; \
		mkdir -p checkpoints/stages/$$steps; \
		cp checkpoints/$*-grid-$(HASH_8).pt checkpoints/$*-grid-$(HASH_8).csv \
			checkpoints/stages/$$steps/ || exit 1; \
	done

lint: $(STAMP)
	$(BIN)/ruff check gridbench planners tests

clean:
	rm -rf $(VENV) build *.egg-info results.sqlite results.sqlite-wal results.sqlite-shm
