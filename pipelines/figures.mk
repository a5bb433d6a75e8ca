# Figure pipeline: every expensive step writes one HDF5 under build/, every
# figure script only plots. Make's dependencies decide what reruns.
BUILD := build
FIG := figures

.PHONY: figures
figures: $(STAMP)
	@mkdir -p $(BUILD) $(FIG)
	@echo "figures: (pipeline grows as the issues land)"
