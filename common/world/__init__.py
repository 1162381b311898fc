"""The simulated world: scenes from real floor plans and other people's houses, a renderer,
noise models, a simulated detector, episodes, metrics and the ObjectNav gymnasium environment."""
