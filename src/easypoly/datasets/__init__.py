"""Dataset formats: nuScenes and KITTI tracking (the synthetic world is :mod:`easypoly.sim`)."""
