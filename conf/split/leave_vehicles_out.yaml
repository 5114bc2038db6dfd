# The leave-vehicles-out split of the shipped CMAP trips (data/catalog), for multi-trip training
# (`experiment=multitrip`) and its evaluation (`hev experiment reproduce`, docs/results.md).
# Unit held out: the household (the CMAP vehicle id is HOUSEHOLD_N; two cars of one household share
# routes and drivers), so no held-out trip comes from a household any training trip comes from.
# Held out: the households of cycle2 (4116813), trip A (4114555) and trip B (4116728), used
# throughout docs/train.md, and two more (4115957, 4116361). Chosen by rule, not by result:
#   training: every other household's vehicles, the first 3 trips of each vehicle (by start time)
#             lasting 400-1900 s (cycle1, 1813 s, is one of them): 28 trips of 11 vehicles,
#             23154 s in all;
#   held out: cycle2, trip A, trip B and the first 2 trips lasting 400-2000 s of each held-out vehicle:
#             15 trips of 6 vehicles, 16699 s.
# tests/unit/test_split.py checks the rule (disjoint households, counts, every id in the catalog) and that
# conf/experiment/multitrip.yaml trains on exactly `train`.
held_out_households: ["4114555", "4115957", "4116361", "4116728", "4116813"]
train:
    - cmap_4033363_3_20070820T065228  # 4033363_3, 1635 s, 22.4 km
    - cmap_4033363_3_20070820T163939  # 4033363_3, 1582 s, 23.4 km
    - cmap_4033363_3_20070821T054528  # 4033363_3, 1111 s, 21.5 km
    - cmap_4105836_2_20070531T140117  # 4105836_2, 1264 s, 14.4 km
    - cmap_4105836_2_20070531T143922  # 4105836_2, 1222 s, 13.9 km
    - cmap_4105836_2_20070531T150736  # 4105836_2, 658 s, 4.8 km
    - cmap_4108468_1_20070622T170642  # 4108468_1, 1861 s, 27.0 km
    - cmap_4108468_1_20070622T195214  # 4108468_1, 687 s, 5.2 km
    - cmap_4108468_1_20070623T115650  # 4108468_1, 433 s, 3.8 km
    - cmap_4108468_2_20070621T150001  # 4108468_2, 749 s, 7.5 km
    - cmap_4108468_2_20070621T181410  # 4108468_2, 401 s, 3.2 km
    - cmap_4108468_2_20070621T183301  # 4108468_2, 422 s, 3.3 km
    - cmap_4111928_1_20070519T044302  # 4111928_1, 805 s, 15.0 km
    - cmap_4111928_1_20070519T172326  # 4111928_1, 843 s, 15.0 km
    - cmap_4111928_1_20070521T102811  # 4111928_1, 1028 s, 7.3 km
    - cmap_4112082_1_20070703T072005  # 4112082_1, 439 s, 4.2 km
    - cmap_4112082_1_20070703T134035  # 4112082_1, 408 s, 3.1 km
    - cmap_4112082_1_20070703T163548  # 4112082_1, 433 s, 4.3 km
    - cmap_4113492_1_20070517T080202  # 4113492_1, 1813 s, 17.9 km
    - cmap_4113492_1_20070517T162007  # 4113492_1, 753 s, 4.0 km
    - cmap_4115766_1_20070328T101851  # 4115766_1, 883 s, 1.4 km
    - cmap_4115766_1_20070328T120520  # 4115766_1, 430 s, 3.0 km
    - cmap_4115766_2_20070328T073126  # 4115766_2, 881 s, 4.8 km
    - cmap_4115766_2_20070328T083509  # 4115766_2, 520 s, 4.2 km
    - cmap_4115766_2_20070328T121609  # 4115766_2, 409 s, 3.3 km
    - cmap_4115985_1_20070423T064751  # 4115985_1, 445 s, 3.5 km
    - cmap_4116880_1_20070423T104946  # 4116880_1, 468 s, 5.4 km
    - cmap_4116880_1_20070423T184639  # 4116880_1, 571 s, 6.6 km
held_out:
    - cmap_4114555_1_20070531T072919  # 4114555_1, 1218 s, 10.4 km
    - cmap_4114555_1_20070531T095816  # 4114555_1, 587 s, 5.7 km
    - cmap_4114555_1_20070531T151938  # 4114555_1, 1407 s, 24.5 km
    - cmap_4115957_1_20070409T200610  # 4115957_1, 538 s, 6.8 km
    - cmap_4115957_1_20070409T205338  # 4115957_1, 875 s, 12.8 km
    - cmap_4116361_1_20070313T121301  # 4116361_1, 1675 s, 14.2 km
    - cmap_4116361_1_20070313T135528  # 4116361_1, 415 s, 3.4 km
    - cmap_4116728_1_20070405T160225  # 4116728_1, 1216 s, 10.2 km
    - cmap_4116728_1_20070405T165334  # 4116728_1, 1912 s, 28.2 km
    - cmap_4116728_1_20070405T180852  # 4116728_1, 1383 s, 16.0 km
    - cmap_4116813_1_20070405T075750  # 4116813_1, 531 s, 7.6 km
    - cmap_4116813_1_20070405T101511  # 4116813_1, 837 s, 7.4 km
    - cmap_4116813_2_20070405T075153  # 4116813_2, 1371 s, 13.0 km
    - cmap_4116813_2_20070405T094105  # 4116813_2, 879 s, 8.2 km
    - cmap_4116813_2_20070405T151200  # 4116813_2, 1855 s, 27.7 km
