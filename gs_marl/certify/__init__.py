"""Game values, certified: which canonical starts blue can hold against every red.

- :mod:`~gs_marl.certify.abstraction`: the claims (a distance threshold per angular cell and
  steps left), their interval step, and the builder (``gs-marl certify build``);
- :mod:`~gs_marl.certify.certificate`: the certificate as a file (arrays, meta, hashes);
- :mod:`~gs_marl.certify.check`: the independent checker (``gs-marl certify check``);
- :mod:`~gs_marl.certify.shield`: a nominal blue kept inside the claims;
- :mod:`~gs_marl.certify.values`: ``leaderboard/game_values.csv`` (``gs-marl certify table``).

This package imports only the core (``gs_marl.config``, ``kernel``, ``suites``).
"""
