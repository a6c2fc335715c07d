"""The built-in pilots, one module a kind; each module registers its pilots (:func:`agents.register_pilot`).

:mod:`.scripted` (``straight``, ``wall-follow``, ``waypoint``, ``random``), :mod:`.human_model`
(``human-model``), :mod:`.keyboard` (``keyboard``), :mod:`.shipped` (the learned pilots whose
models ship in ``agents/models/``). The registry imports every module here before its first lookup.
"""
