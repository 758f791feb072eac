# KITTI tracking (PointRCNN detections), car / pedestrian / cyclist, 10 Hz: frame f is
# stepped at f / 10 s. Ground-plane frame of the camera, no ego motion.
#
# Chosen by leave-one-sequence-out cross-validation on splits/train.seqmap only
# (benchmarks/kitti_cv.py; figures in benchmarks/results/kitti_cv; README, "KITTI tracking").
# Reference per class: AB3DMOT's configuration (preset ab3dmot, nothing fitted), with its
# output: scores in the detector's scale and the matched detection's 2D box, the defaults of
# `easypoly kitti track` (--score-out detector --box2d detection). Procedure: greedy
# coordinate search over structural factors with round values (objective train sAMOTA at 3D
# IoU 0.25, per-frame scores, exact track means). Rule, fixed before any val run: a class
# takes the search's configuration when its cross-validated gain minus the gain's jackknife
# standard error is positive.
#   car:        adopted, min_hit 1 and max_age 10 (CV gain +2.25 sAMOTA, jackknife SE 1.89)
#   pedestrian: kept AB3DMOT's (CV gain -0.58, SE 3.08)
#   cyclist:    kept AB3DMOT's (CV gain +5.94, SE 21.39)
# Then one pre-registered change, no search: easypoly's hit-count factor of the output score
# (lifecycle.hits_tau 1.3, its value in the easypoly preset), taken by a class when its train
# gain (same objective, all ten sequences) minus the gain's jackknife SE is positive:
#   car +0.25 (SE 0.21) and pedestrian +5.02 (SE 2.94): taken; cyclist +4.54 (SE 5.42): not
# Scores: the tracker keeps the matched detection's score (no score filter, no score-based
# death), so any scale works; --score-out detector writes PointRCNN's logits back bit for bit
# where a row carries its detection's score (cyclists; car and pedestrian scores carry the
# hit-count factor below, written as the logit of the tracker's score).
base: ab3dmot

lifecycle:
  # car: confirmed at birth, and kept (predicted, unmatched) for up to 10 missed frames so that
  # it can be matched again; still output for 1 predicted frame (punish_num) as AB3DMOT's
  min_hit: {car: 1, pedestrian: 1, cyclist: 3}
  max_age: {car: 10, pedestrian: 4, cyclist: 4}
  punish_num: {car: 1, pedestrian: 3, cyclist: 3}
  # car and pedestrian: output score x (1 - exp(-hits / 1.3)), so that tracks with one or two
  # hits rank below established ones in the sAMOTA threshold sweep (see the header)
  hits_tau: {default: 0.0, car: 1.3, pedestrian: 1.3}
