# Paper figures: every expensive step writes one HDF5 under build/SCENE/STEP.h5 (scene:
# configs/scenes/SCENE.toml), every figure only plots (figures/NAME.png). The rules come
# from `valvectl figures makefile` (scenes + step table + figure registry, one source;
# each step's code prerequisites computed from its imports) and are regenerated when a
# scene, those tables or any source file they were computed from changes (the generated
# file lists those files as its own prerequisites).
#   make figures      all fifteen PNGs and REPRODUCTION.md (incremental)
#   make fig4c        one figure and only what it needs (aliases: `valvectl figures list`)
BUILD := build
FIG := figures
SCENES := $(wildcard configs/scenes/*.toml)
FIG_RULES := $(BUILD)/figures.mk
FIG_TABLES := valvectl/figures/registry.py valvectl/figures/steps/__init__.py \
              valvectl/figures/makefile.py valvectl/figures/scenes.py \
              valvectl/report/reproduction.py

$(FIG_RULES): $(SCENES) $(FIG_TABLES) | $(STAMP)
	@mkdir -p $(BUILD)
	$(VALVECTL) -q figures makefile --build $(BUILD) --figures $(FIG) --out $@

# only goals that need the figure graph load it (make clean/test/help stay light)
_NOFIG_GOALS := clean help install lint test test-all bench sample-data
ifneq ($(filter-out $(_NOFIG_GOALS),$(MAKECMDGOALS)),)
-include $(FIG_RULES)
endif

# `make figures` runs the graph with one job per core (steps are mostly single-threaded
# imports + short computations); FIG_JOBS=1 for a serial build. FIG_PNGS comes from the
# generated rules, so figures-build is defined after the include.
FIG_JOBS ?= $(shell nproc 2>/dev/null || echo 2)
.PHONY: figures figures-build
figures: $(FIG_RULES) | $(STAMP)
	@$(MAKE) --no-print-directory -j$(FIG_JOBS) -Otarget figures-build
figures-build: $(FIG_PNGS) REPRODUCTION.md
