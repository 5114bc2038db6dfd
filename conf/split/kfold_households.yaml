# k-fold leave-households-out over the shipped CMAP trips (docs/study.md, hevems_cli/splits.py):
#   hev train split=kfold_households split.fold=0   # trains on the other folds' households
#   hev eval split=kfold_households split.fold=0    # scores each policy of fold 0 on its held-out trips
# Households (CMAP vehicle id HOUSEHOLD_N) with at least one trip of 400-2000 s are ordered by
# sha256("SEED:HOUSEHOLD") and dealt round-robin into k folds (balanced to one household, the same on
# any machine, unchanged by the catalog's row order); per vehicle the first 3 such trips (by start
# time) train, the first 2 are held out. tests/unit/test_kfold_split.py checks the partition.
k: 3
