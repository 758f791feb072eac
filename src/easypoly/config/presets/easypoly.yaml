# Easy-Poly (the paper): Fast-Poly plus DTO association, DMM filtering and the life-cycle
# adjustment (LM), with the parameters the paper leaves free chosen for robustness and additions
# beyond the paper (hit-count score factor, low-score stage, DMM weight floor, heading flip,
# constant acceleration for cars and bicycles). The ablation (benchmarks/robust_compare.py
# --tables ablation) builds it up from fastpoly: + DTO, + DMM, + LM (easypoly_lm), + free
# parameters, + each addition. Changes after the search were taken by the rule of
# benchmarks/robust_check.py (train only), as the comments below say.
#
# Free parameters and additions were chosen with benchmarks/robust_tune.py on TRAIN data only:
# the KITTI train sequences as nuScenes-format levels clean / hard / model (easypoly kitti
# to-nuscenes) and the synthetic training world (seed 10, 30 scenes), one objective over all
# four (mean + minimum of the ground-truth-weighted per-class AMOTA gains over fastpoly), 394
# trials (runs: seed 2, benchmarks/results/robust_tune.json); the values below are the medians
# of the ten best trials (rounded), a centre of the good region rather than its luckiest point.
base: [fastpoly, easypoly_lm]

preprocess:
  nms:
    threshold: 0.08                         # every class (paper)
    # Scale-NMS on bicycles (Fast-Poly's 1.4); pedestrians unscaled (Fast-Poly: 1.1), taken by
    # the robust_check rule over five key-frame phases (third step below)
    scale: {default: 1.0, bicycle: 1.4, pedestrian: 1.0}

motion:
  # addition: cars and bicycles at constant acceleration (linear Kalman filter; Fast-Poly:
  # CTRA and Bicycle), the heading a random walk measured from the boxes. Taken one after the
  # other by the robust_check rule (train only), the pedestrian gain unchanged by both: cars
  # objective +7.04 -> +7.70 (CV +7.29, Bicycle +6.48; CA for bus and truck too +7.66), then
  # bicycles +7.70 -> +9.15 (CTRA +7.51; motorcycles too +9.18, not taken). Pedestrians at
  # constant velocity: taken with the rule's conditions widened to five key-frame phases of
  # the KITTI levels (robust_check.py --phases 0 1 2 3 4; the phase-0 clean level alone had
  # been a lucky pedestrian draw, on which CV had lowered their gain). Three steps, one after
  # the other: pedestrian score decay 0.56 (lifecycle below) +8.54 -> +9.06, pedestrian gain
  # +6.1 -> +7.6; then CV +9.91, +9.3 (CA +9.77, +8.5); then pedestrian NMS unscaled +10.65,
  # +10.9 (coasting +10.84, output for 3 frames +10.73: under the 0.5 step)
  model: {car: ca, bicycle: ca, pedestrian: cv}
  # Free: Fast-Poly's fixed noise with Q x 0.78 and R x 3.5 (smoother tracks).
  params:
    bus: &ctra_noise
      q_fixed: {pos: 0.78, vel: 0.78, acc: 0.78, yaw: 0.78, turn: 0.78}
      r_fixed: {pos: 3.5, vel: 3.5, yaw: 3.5}
    car: *ctra_noise
    pedestrian: *ctra_noise
    truck: *ctra_noise
    bicycle:
      q_fixed: {pos: 0.632, vel: 1.264, acc: 0.632, yaw: 0.316, turn: 0.158}
      r_fixed: &bicycle_r {pos: 3.5, vel: 7.0, yaw: 1.75}
    motorcycle:
      q_fixed: {pos: 0.195, vel: 0.39, acc: 0.195, yaw: 0.0975, turn: 0.0488}
      r_fixed: *bicycle_r
    trailer:
      q_fixed: {pos: 0.0312, vel: 0.0624, acc: 0.0312, yaw: 0.0156, turn: 0.0312}
      r_fixed: {pos: 0.0035, vel: 0.007, yaw: 0.00175}

filter:
  # addition: a measured heading more than pi/2 off the track's is turned by pi before the
  # update (detectors flip pedestrians' headings often). Chosen after the robust tuning by a
  # rule fixed before val was looked at: on the train part, over the clean level, three
  # detection seeds of the hard and model levels and three synthetic worlds, the objective
  # (mean + minimum of the four groups' weighted gains over fastpoly) rose from +2.64 to +3.98
  # points and the pedestrian gain from +3.0 to +4.4 (benchmarks/robust_check.py)
  flip_heading: true
  dmm:
    enabled: true
    confidence_weighting: true
    adaptive_noise: true
    r_decrease: 0.9                         # R x 0.9 when |residual| < r_low (paper)
    r_increase: 1.1                         # R x 1.1 when |residual| > r_high
    r_low: 1.0
    r_high: 5.0
    q_decrease: 0.9                         # Q x 0.9 when speed < q_low (m/s)
    q_increase: 1.1                         # Q x 1.1 when speed > q_high (m/s)
    q_low: 1.0
    q_high: 10.0
    scale_min: 0.3                          # free: clamp of the accumulated R / Q scales
    scale_max: 1.4
    # addition: the update weight is 0.75 + 0.25 x score, not the score itself (a weak
    # detection still moves the track; the paper's w = score is weight_floor 0)
    weight_floor: 0.75

association:
  matcher: dto
  # Free: Fast-Poly's stage-1 thresholds + 0.025; stage 2 at 0.6.
  stage1:
    threshold:
      {bicycle: 1.645, bus: 1.185, car: 1.235, motorcycle: 1.625, pedestrian: 1.805,
       trailer: 1.185, truck: 1.245}
  stage2:
    threshold: 0.6
  # addition: the detections under the score filter (down to 0.005) may continue unmatched
  # tracks in a last stage (A-GIoU BEV cost <= 1.43); they never start tracks
  low_score:
    enabled: true
    min_score: 0.005
    threshold: 1.43

lifecycle:
  # Free: Fast-Poly's death thresholds x 1.4; a matched track takes its detection's score (the
  # count part of the score comes from hits_tau)
  death:
    threshold:
      {bicycle: 0.056, bus: 0.112, car: 0.056, motorcycle: 0.056, pedestrian: 0.14,
       trailer: 0.056, truck: 0.056}
  # unmatched tracks are output for 2 frames (Fast-Poly: 1), their scores decayed each frame.
  # The search saw the KITTI levels scored with coasted boxes beyond the camera's view as false
  # positives (no KITTI label exists there) and chose 1; scored in the camera's view
  # (datasets/kitti/camera_view.py), the robust_check rule (objective +0.5, pedestrian gain not
  # lower; train only) took 2: objective +5.27 -> +7.04, pedestrian gain +7.9 -> +10.1 (3: +7.10;
  # on top of 2, coast and Fast-Poly's max_age gave +0.30 each, not taken)
  punish_num: 2
  # a missed pedestrian's score x 0.56 per frame (Fast-Poly's rate) instead of the paper's 0.18
  # (easypoly_lm; the other classes keep the paper's): first step of the phase-widened check
  # (motion above; 0.4 and 0.7 score +9.20 and +9.25: a flat region)
  score_predict:
    decay: {pedestrian: 0.56}
  score_update: detection
  # addition: output score x (1 - exp(-hits / 1.3)): tracks with one or two hits, most of
  # them false positives, rank below established ones in AMOTA's threshold sweep
  hits_tau: 1.3
