# Mira: stylised human lead. Ranges are in the rig's own attribute units.
character: mira
fps: 24
emotions:
  - neutral
  - happy
  - sad
  - angry
  - surprised
  - fearful

controllers:
  # mouth
  - {name: jaw_ctl.open, min: 0.0, max: 1.0, default: 0.0}
  - {name: jaw_ctl.side, min: -1.0, max: 1.0, default: 0.0}
  - {name: jaw_ctl.forward, min: -0.5, max: 1.0, default: 0.0}
  - {name: lip_upper_ctl.raise, min: -1.0, max: 1.0, default: 0.0}
  - {name: lip_lower_ctl.lower, min: -1.0, max: 1.0, default: 0.0}
  - {name: lips_ctl.pucker, min: 0.0, max: 1.0, default: 0.0}
  - {name: lips_ctl.funnel, min: 0.0, max: 1.0, default: 0.0}
  - {name: lips_ctl.press, min: 0.0, max: 1.0, default: 0.0}
  - {name: mouth_corner_L_ctl.smile, min: 0.0, max: 1.0, default: 0.0}
  - {name: mouth_corner_R_ctl.smile, min: 0.0, max: 1.0, default: 0.0}
  - {name: mouth_corner_L_ctl.frown, min: 0.0, max: 1.0, default: 0.0}
  - {name: mouth_corner_R_ctl.frown, min: 0.0, max: 1.0, default: 0.0}
  # tongue
  - {name: tongue_ctl.tip_up, min: -1.0, max: 1.0, default: 0.0}
  - {name: tongue_ctl.out, min: 0.0, max: 1.0, default: 0.0}
  - {name: tongue_ctl.curl, min: -1.0, max: 1.0, default: 0.0}
  # upper face
  - {name: brow_L_ctl.raise, min: -1.0, max: 1.0, default: 0.0}
  - {name: brow_R_ctl.raise, min: -1.0, max: 1.0, default: 0.0}
  - {name: brow_inner_L_ctl.raise, min: -1.0, max: 1.0, default: 0.0}
  - {name: brow_inner_R_ctl.raise, min: -1.0, max: 1.0, default: 0.0}
  - {name: brow_ctl.furrow, min: 0.0, max: 1.0, default: 0.0}
  - {name: lid_upper_L_ctl.close, min: -0.3, max: 1.0, default: 0.0}
  - {name: lid_upper_R_ctl.close, min: -0.3, max: 1.0, default: 0.0}
  - {name: lid_lower_L_ctl.raise, min: 0.0, max: 1.0, default: 0.0}
  - {name: lid_lower_R_ctl.raise, min: 0.0, max: 1.0, default: 0.0}
  - {name: cheek_L_ctl.raise, min: 0.0, max: 1.0, default: 0.0}
  - {name: cheek_R_ctl.raise, min: 0.0, max: 1.0, default: 0.0}
  - {name: nose_L_ctl.sneer, min: 0.0, max: 1.0, default: 0.0}
  - {name: nose_R_ctl.sneer, min: 0.0, max: 1.0, default: 0.0}
  # driven by the layout and body departments, not by the face models
  - {name: eyes_aim_ctl.look_side, min: -1.0, max: 1.0, default: 0.0}
  - {name: eyes_aim_ctl.look_up, min: -1.0, max: 1.0, default: 0.0}
  - {name: head_ctl.nod, min: -30.0, max: 30.0, default: 0.0}

regions:
  mouth:
    controllers:
      - jaw_ctl.*
      - lip_*
      - lips_ctl.*
      - mouth_corner_*
    closure:  # lips shut on p, b, m
      controller: lips_ctl.press
      closed_above: 0.8
  tongue:
    controllers:
      - tongue_ctl.*
  upper:
    controllers:
      - brow_*
      - lid_*
      - cheek_*_ctl.raise
      - nose_*
    smooth_sigma: 1.0
    emotion_content: true

unused:
  - eyes_aim_ctl.*
  - head_ctl.*
