# Every tunable number of the pipeline (DVC params). Later stages add their own sections.
curves:
  reduce_tolerance: 0.001  # key reduction: largest error at any frame, as a share of each curve's range

ingest:
  sample_rate: 16000      # audio decoded to mono at this rate
  silence_dbfs: -50.0     # audio peaking below this is rejected as silent
  audio_slack_frames: 1.0 # audio may end this many frames before the animation
  workers: 4              # concurrent extraction tasks
  lock_timeout_s: 600.0   # wait for another ingest of the same character

# What the pipeline trains: character names from registry/ and their regions (placeholders
# until the train stage exists).
characters:
  - mira
regions:
  - mouth
  - tongue
  - upper
