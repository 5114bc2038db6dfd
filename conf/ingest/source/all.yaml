# Every shipped source, each with its own conf/ingest/source/<name>.yaml (ingest.all_sources);
# `input=` cannot be combined with source=all.
name: all
description: "every source in ingest.all_sources, each on its shipped logs"
input: ""
