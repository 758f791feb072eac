"""nuScenes tracking metrics: the fast evaluator (``fast*``), the devkit wrapper, metric tables."""
