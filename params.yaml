# Every tunable number of the pipeline (DVC params). Later stages add their own sections.
curves:
  reduce_tolerance: 0.001  # key reduction: largest error at any frame, as a share of each curve's range

# What the pipeline trains: character names from registry/ and their regions (placeholders
# until the train stage exists).
characters:
  - mira
regions:
  - mouth
  - tongue
  - upper
