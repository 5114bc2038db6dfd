# hev ingest [source=all|cmap|can10hz] [input=FILE_OR_DIR] [output=DIR] [ingest.strict=true]
#            [ingest.rebuild_catalog=true] [ingest.wait_for_lock=false] [source.csv_separator=semicolon]
# Default: every shipped source (the CMAP real-world logs and the synthetic 10 Hz samples) into
# data/catalog. Sources live in conf/ingest/source/ (the group `source`, found through the search
# path entry below). See docs/ingest.md.
defaults:
  - schema/ingest@_global_
  - hydra: default
  - source: all
  - _self_

# input (null: the source's shipped logs) and output (data/catalog) are the IngestConfig schema's defaults

hydra:
  searchpath:
    # conf/ingest holds the group `source`; hev_conf_dir is registered by hevems_cli.configs.ingest
    - file://${hev_conf_dir:}/ingest
  job:
    name: ingest
