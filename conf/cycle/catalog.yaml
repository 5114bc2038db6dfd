# An ingested trip: cycle=catalog cycle.trip_id=ID [cycle.catalog_dir=DIR]
name: catalog
kind: catalog
