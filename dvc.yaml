# Pipeline stages: ingest -> train (character x region) -> report. Each stage is one `a2r`
# command that runs the same Prefect flow the scheduler runs. Lists in block style.
stages:
  ingest:
    cmd: a2r ingest
    deps:  # the data, then every module the flow imports (tests/test_dvc_stages.py keeps the list whole)
      - data/shots
      - registry
      - a2r/atomic.py
      - a2r/audio_io.py
      - a2r/config.py
      - a2r/curves.py
      - a2r/env.py
      - a2r/extract.py
      - a2r/formats
      - a2r/ingest.py
      - a2r/layout.py
      - a2r/phones.py
      - a2r/problems.py
      - a2r/progress.py
      - a2r/rig.py
      - a2r/shots.py
      - a2r/statcache.py
      - a2r/tables.py
      - a2r/tangents.py
      - a2r/versioning.py
      - a2r/yamldoc.py
      - dcc/a2r_dcc/delivery.py
      - dcc/a2r_dcc/evaluate.py
      - dcc/a2r_dcc/keysdoc.py
      - dcc/a2r_dcc/names.py
      - dcc/a2r_dcc/plan.py
      - dcc/a2r_dcc/runner.py
      - dcc/a2r_dcc/splice.py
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
    deps:  # the data, then every module the flow imports (tests/test_dvc_stages.py keeps the list whole)
      - data/tables
      - registry
      - a2r/atomic.py
      - a2r/audio.py
      - a2r/audio_io.py
      - a2r/augment.py
      - a2r/bundle.py
      - a2r/checkpoints.py
      - a2r/config.py
      - a2r/curves.py
      - a2r/dataset.py
      - a2r/env.py
      - a2r/evaluation.py
      - a2r/experiment.py
      - a2r/keyreduce.py
      - a2r/keys.py
      - a2r/layout.py
      - a2r/model_gate.py
      - a2r/model_lookup.py
      - a2r/model_registry.py
      - a2r/nets
      - a2r/phones.py
      - a2r/plots.py
      - a2r/problems.py
      - a2r/progress.py
      - a2r/pyfunc_logging.py
      - a2r/pyfunc_model.py
      - a2r/rig.py
      - a2r/split.py
      - a2r/tables.py
      - a2r/tangents.py
      - a2r/tracking.py
      - a2r/training.py
      - a2r/versioning.py
      - a2r/yamldoc.py
      - flows/train.py
    params:
      - features
      - augment
      - train
      - cvae
      - audionet
      - keynet
      - keying
      - curves.reduce_tolerance
      - registry
    outs:
      - models/${item.character}-${item.region}
      - plots/${item.character}-${item.region}:
          cache: false
    metrics:
      - metrics/${item.character}-${item.region}.json:
          cache: false
