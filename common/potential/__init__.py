"""The learned goal-distance potential (ours, after PONI): a fully convolutional network that
predicts, from the partial map, how far every block of the goal grid is from each goal
category (:mod:`.model`), trained by supervision on TRAIN scenes (:mod:`.train`,
``python -m common.potential train``), and the decision that acts on it (:mod:`.decision`,
the ``ssag-potential`` agent of :mod:`common.agents.potential_agent`)."""
