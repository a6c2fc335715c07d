"""The trained pilots shipped with the package: ``<name>.zip`` (Stable-Baselines3), ``<name>.md``
(the model card) and ``<name>.json`` (everything the card reports). Load them with
``agents.make_pilot("reckless-ppo")`` / ``make_pilot("adversarial-ppo")``; see ``README.md`` here."""
