"""The ObjectNav task on a scene: true geodesic distances to the goal (``geodesic``), episodes and
episode files (``episodes``), the standard episode sets (``episode_sets``) and the metrics SR,
SPL and DTS (``metrics``).
"""
