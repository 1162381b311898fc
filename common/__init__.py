"""SSAG's pure stages: world, mapping, graph, reasoning, goal selection, planning, learning.

Nothing under ``common`` knows of Zenoh or of the services.
"""
