# The Lv et al. 2019 reproduction's experiments (README.md here says what each found).
#   make -C research/lv2019 table         # paper-table3.md and plots/ from what is recorded
#   make -C research/lv2019 train-paper   # remake the recorded runs (about 8 h on two cores)
# Every recipe runs from the repository root, with the product's .venv: suite and checkpoint
# paths (checkpoints/...) are relative to the root, as the recorded commands are.
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))../..)
THIS := $(ROOT)/research/lv2019/Makefile
STAMP := $(ROOT)/.venv/.installed
GRIDBENCH := $(ROOT)/.venv/bin/gridbench
REPORT := $(ROOT)/.venv/bin/python research/lv2019/report.py
RESULTS := research/lv2019/results
AT_ROOT := cd $(ROOT) &&
SUB_MAKE := $(MAKE) -f $(THIS)

.PHONY: table paper-table3 paper-budget paper-image paper-image-grid save-states train-paper rejected-switches paper-loop fast-loop pn-dqn-seed1-2000k \
	fast-30 precision-bf16 precision-bf16-1200k ratio-2 ratio-2-lr ratio-2-lr35 envs-48-bf16 \
	fast-48 fast-48-seed1

$(STAMP): $(ROOT)/pyproject.toml
	$(MAKE) -C $(ROOT) install

# The paper's Table 3 beside ours (paper-table3.md and its plots), from the shipped checkpoints
# and the study files in results/.
table: $(STAMP)
	$(AT_ROOT) $(REPORT) table

paper-table3: table

TRAIN_SET := --set threads=1 --set eval_every=100000 --no-progress
HASH_5 := cb769bfe2ee7
HASH_8 := f26119edf982
# The budget study: seed 0 of each 8x8 model, continued from the seed study's 400 000 steps
# and kept at each of these totals (a run continued to a larger budget is bit-identical to one
# trained with that budget at once). The 8x8 checkpoints shipped here are the 1 200 000-step
# ones.
STAGES := 400000 800000 1200000
STAGES_pn-dqn := $(STAGES) 1600000 2000000
SHIP_8 := 1200000

# Everything the current product can remake: the seed and budget studies, shipping, the runs
# beyond the paper's budget, the paper-exact loop and the speed runs; about 8 h on two CPU cores
# (two trainings at a time, one thread each), estimated from the measured speed of each part;
# not run end to end in this form. The rejected switches' runs are `rejected-switches` below.
train-paper: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train dqn,p-dqn,n-dqn,pn-dqn --suite suites/random_5x5.yaml \
		--steps 300000 $(TRAIN_SET) --set eval_every=50000
	$(AT_ROOT) $(GRIDBENCH) train dqn,p-dqn,n-dqn,pn-dqn --suite suites/random_8x8.yaml \
		--seeds 0,1,2 --steps 400000 $(TRAIN_SET)
	$(AT_ROOT) $(REPORT) seeds checkpoints/*-grid-$(HASH_8)*.pt
	$(SUB_MAKE) -j2 stages-pn-dqn stages-dqn stages-p-dqn stages-n-dqn pn-dqn-seed1-2000k
	$(AT_ROOT) $(REPORT) ship checkpoints/*-grid-$(HASH_5).pt \
		checkpoints/stages/$(SHIP_8)/*-grid-$(HASH_8).pt
	$(SUB_MAKE) -j2 pn-dqn-beyond-0 pn-dqn-beyond-1
	$(AT_ROOT) $(REPORT) budget checkpoints/stages/*/*-grid-$(HASH_8).pt \
		checkpoints/pn-dqn-grid-$(HASH_8)-seed1.pt checkpoints/seed1-2000k/*.pt \
		checkpoints/beyond/*/*.pt
	$(SUB_MAKE) -j2 paper-loop fast-loop
	$(AT_ROOT) $(REPORT) budget checkpoints/paper-loop/*/pn-dqn-*.pt \
		--out $(RESULTS)/dqn-paper-loop.json
	$(SUB_MAKE) fast-30
	$(AT_ROOT) $(REPORT) budget checkpoints/fast-30/*.pt --out $(RESULTS)/dqn-fast-30.json
	$(SUB_MAKE) -j2 precision-bf16 ratio-2
	$(AT_ROOT) $(REPORT) seeds checkpoints/bf16/*.pt --out $(RESULTS)/dqn-bf16.json
	$(SUB_MAKE) precision-bf16-1200k
	$(AT_ROOT) $(REPORT) budget checkpoints/bf16-2t/*.pt --out $(RESULTS)/dqn-bf16.json
	$(AT_ROOT) $(REPORT) seeds checkpoints/ratio-2/*.pt --out $(RESULTS)/dqn-ratio-2.json
	$(SUB_MAKE) ratio-2-lr
	$(AT_ROOT) $(REPORT) seeds checkpoints/ratio-2-lr/*.pt --out $(RESULTS)/dqn-fast-30.json
	$(SUB_MAKE) -j2 ratio-2-lr35 envs-48-bf16
	$(AT_ROOT) $(REPORT) runs checkpoints/ratio-2-lr35/*.pt checkpoints/envs-48-bf16/*.pt \
		--out $(RESULTS)/dqn-between.json
	$(SUB_MAKE) fast-48 fast-48-seed1
	$(AT_ROOT) $(REPORT) runs checkpoints/fast-48/*-$(HASH_8).pt --out $(RESULTS)/dqn-fast-30.json
	$(AT_ROOT) $(REPORT) runs checkpoints/fast-48/*-seed1.pt --out $(RESULTS)/dqn-fast-seed1.json
	$(SUB_MAKE) table

# Issue 21: every model at the paper's budgets (1.5 M steps on 5x5, 2.0 M on 8x8), seed 0, and
# a second seed of DQN, P-DQN and N-DQN on 8x8 (PN-DQN's second seed is the budget study's), in
# checkpoints/paper/; two trainings at a time, one thread each. Resumable: run it again after an
# interruption and each run goes on from its last saved state (a finished one is skipped).
PAPER_RUNS := $(foreach m,pn-dqn n-dqn p-dqn dqn,paper_5_$(m)_0) \
	$(foreach m,dqn p-dqn n-dqn,paper_8_$(m)_0 paper_8_$(m)_1) paper_8_pn-dqn_0
paper-budget: $(STAMP)
	$(SUB_MAKE) -j2 $(PAPER_RUNS)
	$(AT_ROOT) $(REPORT) paper-budget checkpoints/paper/*/*.pt
	$(AT_ROOT) $(REPORT) ship checkpoints/paper/5x5/*-grid-$(HASH_5).pt \
		checkpoints/paper/8x8/*-grid-$(HASH_8).pt
	$(SUB_MAKE) table

# Issue 21: the paper's 80x80 image observation (Table 1's networks) trained once: PN-DQN on 5x5
# at 300 000 steps (about the two hours this machine gives it), seed 0, one thread; scored like
# the others and set beside the grid run of the same budget (the 300 000-step 5x5 checkpoint
# shipped before the paper-budget runs, taken from git at 0fab7db: `paper-image-grid`). Resumable.
IMAGE_STEPS := 300000
GRID_300K_COMMIT := 0fab7db
paper-image: $(STAMP)
	$(AT_ROOT) $(RESTORE) image/pn-dqn-image-$(HASH_5).state && $(GRIDBENCH) train pn-dqn --suite suites/random_5x5.yaml --seed 0 \
		--steps $(IMAGE_STEPS) $(TRAIN_SET) --set eval_every=50000 --set obs=image \
		--out checkpoints/image/pn-dqn-image-$(HASH_5).pt
	$(SUB_MAKE) paper-image-grid
	$(AT_ROOT) $(REPORT) runs checkpoints/image/pn-dqn-image-$(HASH_5).pt \
		checkpoints/image/grid-300k/pn-dqn-grid-$(HASH_5).pt --out $(RESULTS)/dqn-image.json
	$(SUB_MAKE) table

paper-image-grid: $(STAMP)
	$(AT_ROOT) mkdir -p checkpoints/image/grid-300k
	$(AT_ROOT) for ext in pt csv; do git show \
		$(GRID_300K_COMMIT):planners/dqn/shipped/pn-dqn-grid-$(HASH_5).$$ext \
		> checkpoints/image/grid-300k/pn-dqn-grid-$(HASH_5).$$ext || exit 1; done

# paper_<side>_<model>_<seed>: one of those runs.
paper_%: $(STAMP)
	@set -- $(subst _, ,$*); side=$$1; model=$$2; seed=$$3; \
	if [ $$side = 5 ]; then hash=$(HASH_5); steps=1500000; else hash=$(HASH_8); steps=2000000; fi; \
	if [ $$seed = 0 ]; then suffix=; else suffix=-seed$$seed; fi; \
	cd $(ROOT) && $(RESTORE) paper/$${side}x$${side}/$$model-grid-$$hash$$suffix.state && \
	$(GRIDBENCH) train $$model --suite suites/random_$${side}x$${side}.yaml \
		--seed $$seed --steps $$steps $(TRAIN_SET) \
		--out checkpoints/paper/$${side}x$${side}/$$model-grid-$$hash$$suffix.pt

# An unfinished run's training state outlives the machine it ran on: `save-states` gzips the
# state of every unfinished paper-budget and image run into research/lv2019/states/ (mirroring
# checkpoints/), to be committed, and drops those of finished runs; each run's recipe unpacks
# its saved state when checkpoints/ has none, and resumes from it exactly.
STATES := research/lv2019/states
RESTORE := restore() { g=$(STATES)/$$1.gz; s=checkpoints/$$1; \
	if [ ! -f $$s ] && [ -f $$g ]; then mkdir -p $$(dirname $$s) && gunzip -c $$g > $$s && \
	echo "resuming from $$g"; fi; }; restore
# The repository keeps no file over 5 MiB: a state bigger than that gzipped (the 8x8 DQN and
# P-DQN replay buffers, ~26-32 MB) stays in checkpoints/ on the machine that ran it.
STATE_MAX_BYTES := 5242880
save-states:
	$(AT_ROOT) for s in checkpoints/paper/*/*.state checkpoints/image/*.state; do \
		[ -f "$$s" ] || continue; g=$(STATES)/$${s#checkpoints/}.gz; \
		if [ -f "$${s%.state}.pt" ]; then rm -f "$$g"; \
		else mkdir -p "$$(dirname $$g)" && gzip -c -n "$$s" > "$$g" && \
			if [ $$(stat -c %s "$$g") -gt $(STATE_MAX_BYTES) ]; then rm -f "$$g"; \
				echo "not saved: $$s is over 5 MiB gzipped (kept in checkpoints/ only)"; \
			else echo "saved $$g"; fi; fi; \
	done

stages-%: $(STAMP)
	$(AT_ROOT) for steps in $(or $(STAGES_$*),$(STAGES)); do \
		$(GRIDBENCH) train $* --suite suites/random_8x8.yaml --steps $$steps \
			$(TRAIN_SET) || exit 1; \
		mkdir -p checkpoints/stages/$$steps; \
		cp checkpoints/$*-grid-$(HASH_8).pt checkpoints/$*-grid-$(HASH_8).csv \
			checkpoints/stages/$$steps/ || exit 1; \
	done

# A second PN-DQN seed at the paper's budget, continued from the seed study's 400 000 steps
# (whose checkpoint stays where it is).
pn-dqn-seed1-2000k: $(STAMP)
	$(AT_ROOT) mkdir -p checkpoints/seed1-2000k
	$(AT_ROOT) cp checkpoints/pn-dqn-grid-$(HASH_8)-seed1.state checkpoints/seed1-2000k/
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --seed 1 --steps 2000000 \
		$(TRAIN_SET) --out checkpoints/seed1-2000k/pn-dqn-grid-$(HASH_8)-seed1.pt

# PN-DQN beyond the paper's budget: seeds 0 and 1 continued from their 2 000 000-step states
# (the budget study's and the second seed's) and kept at each of these totals in
# checkpoints/beyond/<steps>/.
BEYOND_STEPS := 2400000 2800000 3200000
beyond_suffix = $(if $(filter 0,$1),,-seed$1)
beyond_from_0 := checkpoints/pn-dqn-grid-$(HASH_8).state
beyond_from_1 := checkpoints/seed1-2000k/pn-dqn-grid-$(HASH_8)-seed1.state
pn-dqn-beyond-%: $(STAMP)
	$(AT_ROOT) mkdir -p checkpoints/beyond
	$(AT_ROOT) cp $(beyond_from_$*) checkpoints/beyond/
	$(AT_ROOT) for steps in $(BEYOND_STEPS); do \
		$(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --seed $* --steps $$steps \
			$(TRAIN_SET) --out checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt \
			|| exit 1; \
		mkdir -p checkpoints/beyond/$$steps; \
		cp checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt \
			checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).csv \
			checkpoints/beyond/$$steps/ || exit 1; \
	done

# The paper-exact loop against the default on 5x5 (PN-DQN, seed 0): the same number of steps,
# then the default continued to 600 000 and 1 400 000 steps (about the paper-exact run's wall
# time), each budget kept in its own folder.
paper-loop: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_5x5.yaml --set paper=true \
		--steps 150000 --set threads=1 --no-progress \
		--out checkpoints/paper-loop/paper/pn-dqn-paper.pt

fast-loop: $(STAMP)
	$(AT_ROOT) for steps in 150000 600000 1400000; do \
		$(GRIDBENCH) train pn-dqn --suite suites/random_5x5.yaml --steps $$steps \
			--set threads=1 --no-progress --out checkpoints/paper-loop/pn-dqn-fast.pt || exit 1; \
		mkdir -p checkpoints/paper-loop/fast-$$steps; \
		cp checkpoints/paper-loop/pn-dqn-fast.pt checkpoints/paper-loop/pn-dqn-fast.csv \
			checkpoints/paper-loop/fast-$$steps/ || exit 1; \
	done

# One PN-DQN 8x8 run at the paper's 2.0 M steps given both cores, with half the default's replay
# ratio (64 environments, 2 replayed samples per step) and bfloat16 arithmetic: the speed target.
fast-30: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		--set num_envs=64 --set precision=bfloat16 --set threads=2 --set eval_every=100000 \
		--no-progress --out checkpoints/fast-30/pn-dqn-grid-$(HASH_8).pt

# Its two changes one at a time, one thread each: bfloat16 alone (PN-DQN 8x8 seed 0, 400 000
# steps) and the halved replay ratio alone (1 200 000 steps), each beside the default run of
# the same seed and budget.
precision-bf16: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 400000 \
		$(TRAIN_SET) --set eval_every=50000 --set precision=bfloat16 \
		--out checkpoints/bf16/pn-dqn-grid-$(HASH_8).pt

# bfloat16 at the default replay ratio given both cores, 1 200 000 steps (its speed there).
precision-bf16-1200k: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 1200000 \
		--set precision=bfloat16 --set threads=2 --set eval_every=100000 --no-progress \
		--out checkpoints/bf16-2t/pn-dqn-grid-$(HASH_8).pt

ratio-2: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 1200000 \
		$(TRAIN_SET) --set num_envs=64 --out checkpoints/ratio-2/pn-dqn-grid-$(HASH_8).pt

# Half the replay ratio with a larger step size to make up for the halved number of updates:
# lr 5e-4 given both cores (timed: the loop of every half-ratio float32 run), then lr 3.5e-4
# and, between the two ratios, 48 environments (2.67 replayed samples per step) in bfloat16,
# those two one thread each (PN-DQN 8x8 seed 0, 2.0 M steps).
ratio-2-lr: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		--set num_envs=64 --set lr=5e-4 --set threads=2 --set eval_every=100000 \
		--no-progress --out checkpoints/ratio-2-lr/pn-dqn-grid-$(HASH_8).pt

ratio-2-lr35: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		$(TRAIN_SET) --set num_envs=64 --set lr=3.5e-4 \
		--out checkpoints/ratio-2-lr35/pn-dqn-grid-$(HASH_8).pt

envs-48-bf16: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		$(TRAIN_SET) --set num_envs=48 --set precision=bfloat16 \
		--out checkpoints/envs-48-bf16/pn-dqn-grid-$(HASH_8).pt

# 48 environments in bfloat16 given both cores: its speed, and a second run of it (seed 0);
# fast-48-seed1: the same with seed 1, beside the default's seed 1.
fast-48: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		--set num_envs=48 --set precision=bfloat16 --set threads=2 --set eval_every=100000 \
		--no-progress --out checkpoints/fast-48/pn-dqn-grid-$(HASH_8).pt

fast-48-seed1: $(STAMP)
	$(AT_ROOT) $(GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps 2000000 \
		--seed 1 --set num_envs=48 --set precision=bfloat16 --set threads=2 \
		--set eval_every=100000 --no-progress \
		--out checkpoints/fast-48/pn-dqn-grid-$(HASH_8)-seed1.pt

# -- the rejected switches (README.md, "Rejected switches") ------------------------------------
# target_bn, lr_decay and select were tried, recorded (results/dqn-target-bn.json,
# dqn-lr-decay.json, dqn-select.json) and removed from the product; commit $(SWITCHES_COMMIT)
# is the last that has them. These targets train with a gridbench installed from that commit
# (its own checkout and .venv) and evaluate with this one, e.g.
#   git worktree add ../gridbench-$(SWITCHES_COMMIT) $(SWITCHES_COMMIT)
#   make -C ../gridbench-$(SWITCHES_COMMIT) install
#   make -C research/lv2019 rejected-switches \
#       SWITCHES_GRIDBENCH=$PWD/../gridbench-$(SWITCHES_COMMIT)/.venv/bin/gridbench
# They continue runs of train-paper (the seed study, checkpoints/beyond/), so they come after it.
SWITCHES_COMMIT := 838edb1
SWITCHES_GRIDBENCH ?=
OLD_GRIDBENCH = $(or $(SWITCHES_GRIDBENCH),$(error set SWITCHES_GRIDBENCH to the gridbench \
	command of a checkout of commit $(SWITCHES_COMMIT): these switches are no longer in the product))

rejected-switches: $(STAMP)
	$(SUB_MAKE) -j2 $(addprefix target-bn-,$(TARGET_BN_RUNS))
	$(AT_ROOT) $(REPORT) seeds checkpoints/target-bn/*.pt --out $(RESULTS)/dqn-target-bn.json
	$(SUB_MAKE) -j2 $(addprefix lr-decay-,$(LR_DECAY_STEPS))
	$(AT_ROOT) $(REPORT) seeds checkpoints/lr-linear/*.pt --out $(RESULTS)/dqn-lr-decay.json
	$(SUB_MAKE) -j2 select-pn-dqn-0 select-pn-dqn-1
	$(AT_ROOT) $(REPORT) select checkpoints/select/*.pt checkpoints/select/last/*.pt
	$(SUB_MAKE) table

# Seed-study runs that diverged (TD loss 40-347), retrained with the target network
# normalising with the batch's statistics: target-bn-<model>-<seed>.
TARGET_BN_RUNS := n-dqn-0 n-dqn-2 dqn-1 p-dqn-1 pn-dqn-0
tb_seed = $(lastword $(subst -, ,$1))
tb_model = $(patsubst %-$(call tb_seed,$1),%,$1)
target-bn-%: $(STAMP)
	$(AT_ROOT) $(OLD_GRIDBENCH) train $(call tb_model,$*) --suite suites/random_8x8.yaml \
		--steps 400000 --seed $(call tb_seed,$*) $(TRAIN_SET) --set eval_every=50000 \
		--set target_bn=batch \
		--out checkpoints/target-bn/$(call tb_model,$*)-grid-$(HASH_8)$(if $(filter 0,$(call tb_seed,$*)),,-seed$(call tb_seed,$*)).pt

# PN-DQN 8x8 with the learning rate falling linearly to 0: its schedule depends on the budget,
# so each budget is a run of its own.
LR_DECAY_STEPS := 1200000 2000000
lr-decay-%: $(STAMP)
	$(AT_ROOT) $(OLD_GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --steps $* \
		$(TRAIN_SET) --set eval_every=50000 --set lr_decay=linear \
		--out checkpoints/lr-linear/pn-dqn-$*.pt

# The two beyond runs continued 800 000 steps further with select=best (the checkpoint keeps
# the weights that scored best on validation scenarios), then their last weights written beside
# (checkpoints/select/last/): select-pn-dqn-<seed>.
SELECT_STEPS_0 := 4000000
SELECT_STEPS_1 := 3600000
select-pn-dqn-%: $(STAMP)
	$(AT_ROOT) mkdir -p checkpoints/select/last
	$(AT_ROOT) cp checkpoints/beyond/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).state \
		checkpoints/select/
	$(AT_ROOT) $(OLD_GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --seed $* \
		--steps $(SELECT_STEPS_$*) $(TRAIN_SET) --set eval_every=50000 --set select=best \
		--out checkpoints/select/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt
	$(AT_ROOT) cp checkpoints/select/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).state \
		checkpoints/select/last/
	$(AT_ROOT) $(OLD_GRIDBENCH) train pn-dqn --suite suites/random_8x8.yaml --seed $* \
		--steps $(SELECT_STEPS_$*) $(TRAIN_SET) --set eval_every=50000 --set select=last \
		--out checkpoints/select/last/pn-dqn-grid-$(HASH_8)$(call beyond_suffix,$*).pt
