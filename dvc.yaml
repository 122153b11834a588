# Pipeline stages: ingest -> train (character x region) -> report. Each stage is one `a2r`
# command that runs the same Prefect flow the scheduler runs. Lists in block style.
stages:
  ingest:
    cmd: a2r ingest
    deps:
      - data/shots
      - registry
      - a2r/audio_io.py
      - a2r/curves.py
      - a2r/extract.py
      - a2r/formats
      - a2r/ingest.py
      - a2r/shots.py
      - a2r/tables.py
      - flows/ingest.py
    params:
      - ingest
    outs:
      - data/tables
      - data/quarantine
