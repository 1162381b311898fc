"""The Situational Semantic Augmented Graph (paper §3.2): online room segmentation, room node
and edge features, the object–room co-occurrence matrix, and the RoomGraph value."""
