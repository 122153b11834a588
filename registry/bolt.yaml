# Bolt: cartoon robot sidekick, animated on a 30 fps show. Ranges are in the rig's own units.
character: bolt
fps: 30
emotions:
  - neutral
  - happy
  - sad
  - angry
  - surprised
  - fearful

controllers:
  # mouth (a hinged jaw and a flexible lip band)
  - {name: ctrl_jaw.open, min: 0.0, max: 10.0, default: 0.0}
  - {name: ctrl_jaw.slide, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_lipBand_upper.up, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_lipBand_lower.down, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_lipBand.close, min: 0.0, max: 10.0, default: 0.0}
  - {name: ctrl_lipBand.narrow, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_mouthCorner_L.pull, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_mouthCorner_R.pull, min: -10.0, max: 10.0, default: 0.0}
  # tongue
  - {name: ctrl_tongue.raise, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_tongue.extend, min: 0.0, max: 10.0, default: 0.0}
  # upper face (brow plates and shutter lids)
  - {name: ctrl_browPlate_L.up, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_browPlate_R.up, min: -10.0, max: 10.0, default: 0.0}
  - {name: ctrl_browPlate_L.tilt, min: -45.0, max: 45.0, default: 0.0}
  - {name: ctrl_browPlate_R.tilt, min: -45.0, max: 45.0, default: 0.0}
  - {name: ctrl_shutter_L.close, min: 0.0, max: 10.0, default: 0.0}
  - {name: ctrl_shutter_R.close, min: 0.0, max: 10.0, default: 0.0}
  - {name: ctrl_iris_L.size, min: 0.5, max: 1.5, default: 1.0}
  - {name: ctrl_iris_R.size, min: 0.5, max: 1.5, default: 1.0}
  # props and secondary motion, animated by hand
  - {name: ctrl_antenna.bend, min: -90.0, max: 90.0, default: 0.0}
  - {name: ctrl_visor.glow, min: 0.0, max: 1.0, default: 0.5}

regions:
  mouth:
    controllers:
      - ctrl_jaw.*
      - ctrl_lipBand*
      - ctrl_mouthCorner_?.pull
    closure:  # lips shut on p, b, m
      controller: ctrl_lipBand.close
      closed_above: 0.8
  tongue:
    controllers:
      - ctrl_tongue.*
  upper:
    controllers:
      - ctrl_browPlate_*
      - ctrl_shutter_*
      - ctrl_iris_*
    smooth_sigma: 1.25  # frames: the same time span as mira's 1.0 at 24 fps
    emotion_content: true

unused:
  - ctrl_antenna.*
  - ctrl_visor.*
