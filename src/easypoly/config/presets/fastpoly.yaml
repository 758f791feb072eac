# Fast-Poly baseline (public code, CenterPoint detections): the paper's "original state" (OS).
# Values from Fast-Poly's nuScenes config (see DESIGN.md, "The Fast-Poly baseline") and its
# code's behaviour, nothing added: scores strictly above the threshold pass, no heading flip,
# no slip clip, and its fixed per-step diagonal noise (motion.params below).
classes: [bicycle, bus, car, motorcycle, pedestrian, trailer, truck]

preprocess:
  score_threshold:
    {bicycle: 0.15, bus: 0.12, car: 0.16, motorcycle: 0.16, pedestrian: 0.19, trailer: 0.13,
     truck: 0.0}
  keep_at_threshold: false
  nms:
    enabled: true
    metric:
      {bicycle: a_giou_bev, bus: a_giou_bev, car: iou_bev, motorcycle: iou_bev,
       pedestrian: a_giou_bev, trailer: iou_bev, truck: a_giou_bev}
    threshold: 0.08
    scale: {default: 1.0, bicycle: 1.4, pedestrian: 1.1}
    gate_distance: 5.0

motion:
  model:
    {bicycle: bicycle, bus: ctra, car: ctra, motorcycle: bicycle, pedestrian: ctra,
     trailer: cv, truck: ctra}
  bicycle: {wheelbase_ratio: 0.8, rear_ratio: 0.5, max_slip: null}
  # Fast-Poly's noise: Q fixed per step (its frame interval is fixed), R and new-track P
  # fixed, all diagonal; given per kind of state (pos, vel = speed or velocity, acc, yaw,
  # turn = yaw rate or slip), so that they survive a change of a class's model. CTRA: Q = R
  # = I, P0 of its "car" entry. Bicycle: Q = q I with the speed x 2 and yaw / 2 (q = 0.81
  # bicycle, 0.25 motorcycle), R = I with vx, vy x 2 and yaw / 2, P0 10 with the speed 1000;
  # its state holds the steering angle, whose variances map onto the slip through tan(slip) =
  # 0.5 tan(steer) (x 0.25); it also filters the length, which the size filter keeps here.
  # CV (trailer): Q = 0.04 I with vx, vy x 2 and yaw / 2, R = 0.001 I likewise, P0 0.01 I.
  params:
    default: {}
    bus: &ctra_noise
      q_fixed: {pos: 1, vel: 1, acc: 1, yaw: 1, turn: 1}
      r_fixed: {pos: 1, vel: 1, yaw: 1}
      p0_fixed: {pos: 4, vel: 1000, acc: 4, yaw: 1, turn: 0.1}
    car: *ctra_noise
    pedestrian: *ctra_noise
    truck: *ctra_noise
    bicycle:
      q_fixed: {pos: 0.81, vel: 1.62, acc: 0.81, yaw: 0.405, turn: 0.2025}
      r_fixed: &bicycle_r {pos: 1, vel: 2, yaw: 0.5}
      p0_fixed: &bicycle_p0 {pos: 10, vel: 1000, acc: 10, yaw: 10, turn: 2.5}
    motorcycle:
      q_fixed: {pos: 0.25, vel: 0.5, acc: 0.25, yaw: 0.125, turn: 0.0625}
      r_fixed: *bicycle_r
      p0_fixed: *bicycle_p0
    trailer:
      q_fixed: {pos: 0.04, vel: 0.08, acc: 0.04, yaw: 0.02, turn: 0.04}
      r_fixed: {pos: 0.001, vel: 0.002, yaw: 0.0005}
      p0_fixed: {pos: 0.01, vel: 0.01, acc: 0.01, yaw: 0.01, turn: 0.01}

filter:
  dmm: {enabled: false}
  flip_heading: false
  size:
    mode: {default: median, pedestrian: mean}
    window: 3

association:
  matcher: hungarian
  stage1:
    metric: {default: a_giou_3d, bus: a_giou_bev}
    threshold:
      {bicycle: 1.62, bus: 1.16, car: 1.21, motorcycle: 1.6, pedestrian: 1.78, trailer: 1.16,
       truck: 1.22}
    gate_distance: 3.0
  stage2:
    enabled: true
    metric: a_giou_bev
    threshold: 1.0

lifecycle:
  min_hit: 1
  max_age: {bicycle: 10, bus: 10, car: 15, motorcycle: 20, pedestrian: 10, trailer: 10, truck: 20}
  score_predict:
    mode: multiply
    decay:
      {bicycle: 0.14, bus: 0.3, car: 0.52, motorcycle: 0.56, pedestrian: 0.56, trailer: 0.52,
       truck: 0.22}
  score_update: parallel
  death:
    mode: average
    threshold:
      {bicycle: 0.04, bus: 0.08, car: 0.04, motorcycle: 0.04, pedestrian: 0.1, trailer: 0.04,
       truck: 0.04}
  punish_num: 1
