"""The multi-channel semantic map built online from RGB-D detections and the estimated pose
(paper §3.1)."""
