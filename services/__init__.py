"""The SSAG services over Zenoh (issue 5): ``python -m services.actor``, ``python -m
services.learner`` and ``python -m services.evaluator``; ``deploy/local_all.py`` runs them on
one machine. The loops are pure modules (``actor.actor``, ``learner.learner``); the
``service`` modules put them on a :mod:`common.transport.session`."""
