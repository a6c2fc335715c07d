"""The parts of the report, one module each; each ends with ``register_part(Part(...))``."""
