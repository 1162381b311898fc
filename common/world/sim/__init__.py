"""What the agent senses and how it moves: the renderer (``render``, ``render_kernels``), the
simulated detector (``detector``), odometry and actuation noise (``noise``), the action set
(``actions``) and the ObjectNav gymnasium environment that ties them to a scene (``env``).
"""
