# Every tunable number of the pipeline (DVC params). Later stages add their own sections.
curves:
  reduce_tolerance: 0.001  # key reduction: largest error at any frame, as a share of each curve's range

ingest:
  silence_dbfs: -50.0     # audio peaking below this is rejected as silent
  audio_slack_frames: 1.0 # audio may end this many frames before the animation
  workers: 4              # concurrent extraction tasks
  shots_per_task: 32      # most shots one extraction task takes on (each task costs Prefect's server CPU)
  processes: null         # worker processes doing the extraction: null = one per core, 0 = the flow's own
  lock_timeout_s: 600.0   # wait for another ingest of the same character

features:
  sample_rate: 16000      # nominal; resampled so mel columns land on frame boundaries
  n_mels: 40
  n_fft: 512
  mels_per_frame: 4       # mel columns per animation frame
  window_frames: 12       # frames one audio window spans (0.5 s at 24 fps); even
  fmin: 60.0
  fmax: 7600.0
  level: line             # levels relative to the line's speech level ("absolute": as recorded)
  floor_db: 60.0          # ...and nothing kept more than this far below it

augment:                  # training hears every line through other recordings too (a2r/augment.py)
  copies: 3               # random recording chains per training line, beside its own
  gain_db: [-25.0, 10.0]  # level change
  snr_db: [5.0, 50.0]     # speech over the added room tone, hum and hiss
  reverb_share: 0.5
  rt60_s: [0.15, 0.7]
  band_share: 0.5         # share of chains band-limited, to low_hz-high_hz
  low_hz: [60.0, 400.0]
  high_hz: [3000.0, 8000.0]
  colour_db: 6.0          # largest boost or cut of a microphone's colour
  warp: [0.88, 1.14]      # formants and pitch of other voices (VTLP of the mel filterbank)

train:
  seed: 0
  val_share: 0.15         # training shots kept aside for early stopping (by a hash of the name)
  max_epochs: 200
  patience: 40            # epochs without a better validation loss before stopping
  lr_patience: 10         # ...and before halving the learning rate
  lr: 0.002
  weight_decay: 0.0001
  weight_average: 0.98    # per-step decay of the running mean of the weights that is validated and kept
  frames_per_batch: 256   # C-VAE
  chunk_frames: 96        # AudioNet and KeyNet train on shots cut into chunks this long
  chunks_per_batch: 8
  mel_noise: 0.0          # std of training-time noise on normalised mels
  mel_mask_bins: 0        # widest band of mel bins masked per training chunk

cvae:
  latent: 12
  hidden: 128
  kl_weight: 0.0003

audionet:
  channels: 96
  gru: 64
  hidden: 128
  decoded_weight: 4.0     # decoded controller error through the frozen decoder, beside the latent error
  closure_weight: 16.0    # extra weight of that error on frames where the animator's lips are shut
  dropout: 0.0            # on the GRU's input and output, in training

keynet:
  channels: 96
  context_frames: 3
  focal_gamma: 2.0
  key_alpha: 0.75
  slope_weight: 100.0     # slopes are small numbers (share of range per frame): weigh them up

keying:
  min_spacing: 2          # frames between keys of one controller, at least
  slope_prior: 0.1        # pull of KeyNet's slopes against the dense curve's shape
  snap_frames: 1          # a key moves this far at most onto a turning point of the dense curve

registry:                 # the promotion gate: a new version becomes champion unless, on the same held-out
                          # shots as the champion, it is worse by more than these
  value_rmse_rel: 0.02    # value_rmse above the champion's by more than this share of it
  curve_rmse_rel: 0.02
  key_f1_abs: 0.02        # key_f1 below the champion's by more than this
  bilabial_closure_abs: 0.05
  emotion_accuracy_abs: 0.05

# What the pipeline trains: character names from registry/ and their regions (the train stage
# of dvc.yaml is a matrix over both).
characters:
  - mira
regions:
  - mouth
  - tongue
  - upper
