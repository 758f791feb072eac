"""KITTI tracking metrics: 3D MOT with AB3DMOT's protocol (``mot``), HOTA, CLEAR and identity."""
