"""Tracking across frames: `tracker` (Kalman filter + assignment: track ids and ground
velocities), `frames` (a parsed Frame's detections and robots given their track ids),
`metrics` (MOTA, IDF1 and ID switches against a synthetic match's identities, by motmetrics)."""
