# AB3DMOT baseline (public code, xinshuoweng/AB3DMOT, its later version with per-class
# settings): KITTI, PointRCNN detections, no ego motion. Values from its code, nothing tuned:
# AB3DMOT_libs/model.py (get_param for det_name pointrcnn, prediction / update / birth /
# output), kalman_filter.py (KF), matching.py (data_association), dist_metrics.py (iou with
# giou_3d, dist3d). Run it with `--score-scale raw --box2d detection`: AB3DMOT keeps
# PointRCNN's logits (no score filter: score_threshold -10000) and writes, per track and frame,
# the last matched detection's score and 2D box (see README, "KITTI tracking").
classes: [car, pedestrian, cyclist]

preprocess:
  score_threshold: -.inf
  score_transform: none
  nms: {enabled: false}

motion:
  # its filter: x, y, z at constant velocity, heading and w, l, h random walks (10 states)
  model: cv_box
  measure_velocity: false
  # filterpy's defaults R = Q = P = I, then Q x 0.01 on the velocities, P x 1000 on the
  # velocities and P x 10 on all: per frame Q = 1 (velocity 0.01), R = 1, P0 = 10 (velocity
  # 1e4). Its velocities are in m per frame, ours in m/s (x 10 at 10 Hz): variances x 100.
  params:
    default:
      q_fixed: {pos: 1.0, vel: 1.0, yaw: 1.0, size: 1.0}
      r_fixed: {pos: 1.0, yaw: 1.0, size: 1.0}
      p0_fixed: {pos: 10.0, vel: 1.0e6, yaw: 10.0, size: 10.0}
      z_ref_offset: 0.5  # it filters the bottom centre (KITTI's location), not the centre

filter:
  dmm: {enabled: false}
  # it turns the track's heading by pi when the detection's is more than 90 degrees away and
  # keeps the difference acute: the same residual as turning the measurement
  flip_heading: true

association:
  # "hungar": Hungarian on the whole affinity matrix, then pairs below the threshold
  # dropped, i.e. our "dto" (optimal assignment, then the threshold); greedy for pedestrians
  matcher: {default: dto, pedestrian: greedy}
  stage1:
    # car GIoU 3D >= -0.2, pedestrian GIoU 3D >= -0.4, cyclist 3D centre distance <= 2 m;
    # costs 1 - GIoU and the distance. Every pair is compared (no gate).
    metric: {car: giou_3d, pedestrian: giou_3d, cyclist: d_center_3d}
    threshold: {car: 1.2, pedestrian: 1.4, cyclist: 2.0}
    gate_distance: 1.0e6
  stage2: {enabled: false}

lifecycle:
  # output while hits >= min_hits or in the first min_hits frames, and time_since_update <
  # max_age (so max_age - 1 predicted frames); a track dies after max_age missed frames,
  # confirmed or not
  min_hit: {car: 3, pedestrian: 1, cyclist: 3}
  warmup: true
  tentative_death: max_age
  max_age: {car: 2, pedestrian: 4, cyclist: 4}
  punish_num: {car: 1, pedestrian: 3, cyclist: 3}
  # the matched detection's score, kept while predicted; no score-based death
  score_predict: {mode: multiply, decay: 1.0}
  score_update: detection
  death: {mode: latest, threshold: -.inf}
