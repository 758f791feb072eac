# KITTI tracking (PointRCNN detections), car / pedestrian / cyclist, 10 Hz: frame f
# is stepped at f / 10 s. Ground-plane frame of the camera, no ego motion. Scores
# are probabilities: the KITTI reader maps PointRCNN's logits through the sigmoid.
# Tuned by benchmarks/kitti_tune.py on splits/train.seqmap only (objective sAMOTA +
# MOTA at 3D IoU 0.25, each class on its own; see benchmarks/results/kitti_tune).
# Round 4 scored trials with exact track means (no re-averaging drift, see
# easypoly.eval.kitti): car took its winner (train gain 5.26, jackknife SE 1.77);
# the pedestrian (+7.70, SE 8.53) and cyclist (+13.13, SE 11.85) winners stayed under
# 2 SE on train's few tracks, so those classes keep their round-3 values.
classes: [car, pedestrian, cyclist]
preprocess:
  score_threshold: {default: 0.0, car: 0.1780772519633802, pedestrian: 0.13398709143742626,
    cyclist: 0.24356754755501703}
  score_transform: none
  nms:
    enabled: true
    metric: {default: iou_bev}
    threshold: {default: 0.08, car: 0.7835948381199258, pedestrian: 1.0, cyclist: 1.0}
    scale: {default: 1.0}
    gate_distance: 5.0
motion:
  model: {default: ctra, car: ca, pedestrian: ca, cyclist: ca}
  measure_velocity: false
  bicycle: {wheelbase_ratio: 0.6, rear_ratio: 0.3}
  params:
    default: {}
    car: {pos_std: 0.029031597491812212, yaw_std: 0.8761099841454504, init_vel_std_unknown: 9.089365544459655,
      jerk_std: 2.850359286261702, yaw_rate_std: 4.347157433166822}
    pedestrian: {pos_std: 0.013727792034854042, yaw_std: 0.4846164460563322, init_vel_std_unknown: 10.78530799051414,
      jerk_std: 0.2760332739131755, yaw_rate_std: 6.446603369253767}
    cyclist: {pos_std: 0.019943267009160773, yaw_std: 0.27035028262203414, init_vel_std_unknown: 0.5620860041301803,
      jerk_std: 0.9763705300186817, yaw_rate_std: 8.18246768524806}
filter:
  dmm: {enabled: false, confidence_weighting: true, adaptive_noise: true, r_decrease: 0.9,
    r_increase: 1.1, r_low: 1.0, r_high: 5.0, q_decrease: 0.9, q_increase: 1.1, q_low: 1.0,
    q_high: 10.0, scale_min: 0.1, scale_max: 10.0}
  size:
    mode: {default: median, car: median, pedestrian: mean, cyclist: median}
    window: {default: 3, car: 3, pedestrian: 2, cyclist: 4}
  flip_heading: true
association:
  matcher: {default: hungarian, car: greedy}
  stage1:
    metric: {default: a_giou_3d, car: iou_bev, pedestrian: giou_bev, cyclist: a_giou_bev}
    threshold: {default: 1.0, car: 0.982331639148461, pedestrian: 1.5346418775686266,
      cyclist: 1.0708181544700701}
    gate_distance: 5.0
  stage2:
    enabled: true
    metric: {default: a_giou_bev, car: a_giou_bev, pedestrian: giou_bev, cyclist: giou_bev}
    threshold: {default: 1.0, car: -1.0, pedestrian: 1.8507948987127074, cyclist: -1.0}
    matcher: null
    gate_distance: 3.0
lifecycle:
  min_hit: {default: 3, car: 1}
  warmup: true
  max_age: {default: 10, car: 15, pedestrian: 42, cyclist: 11}
  score_predict:
    mode: multiply
    decay: {default: 0.5, car: 0.42702417520127506, pedestrian: 0.8197578586007532,
      cyclist: 0.7684350557801858}
  score_update: {default: parallel, car: parallel}
  death:
    mode: average
    threshold: {default: 0.04, car: 0.2211846206985378, pedestrian: 0.5435983626648339,
      cyclist: 0.33581347537626927}
  punish_num: {default: 1, car: 2}
