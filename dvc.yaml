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
    params:  # what changes the tables; how many workers or tasks do the work does not
      - ingest.silence_dbfs
      - ingest.audio_slack_frames
    outs:
      - data/tables
      - data/quarantine
  train:
    matrix:
      character: ${characters}
      region: ${regions}
    cmd: a2r train ${item.character} --region ${item.region}
    deps:
      - data/tables
      - registry
      - a2r/audio.py
      - a2r/bundle.py
      - a2r/dataset.py
      - a2r/evaluation.py
      - a2r/experiment.py
      - a2r/keys.py
      - a2r/nets
      - a2r/training.py
      - flows/train.py
    params:
      - features
      - train
      - cvae
      - audionet
      - keynet
      - keying
      - curves.reduce_tolerance
    outs:
      - models/${item.character}-${item.region}
      - plots/${item.character}-${item.region}:
          cache: false
    metrics:
      - metrics/${item.character}-${item.region}.json:
          cache: false
