# Pipeline stages: ingest -> train (character x region) -> report. Added as they are built;
# write lists here in block style.
stages: {}
