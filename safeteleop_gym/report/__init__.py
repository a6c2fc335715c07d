"""``safeteleop report``: every number and figure the README and the docs quote, from one command.

=========================== ======================================================================
:mod:`.cli`                 the command: run the parts, write the results, rewrite the docs' markers
:mod:`.part`                a part (one experiment) and the registry of parts
:mod:`.parts`               the parts, one module each (paper scenarios, Table I, headline, ...)
:mod:`.results`             one stamped JSON document per part (``docs/results/<part>.json``)
:mod:`.markdown`            the markers in Markdown that quote results, filled in and checked
:mod:`.provenance`          code version, source and model hashes, machine and load
=========================== ======================================================================
"""
