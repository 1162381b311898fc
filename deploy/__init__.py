"""Deployment: the single-machine runner (local_all.py), its learning-curve report and the
multi-machine config examples (*.toml)."""
