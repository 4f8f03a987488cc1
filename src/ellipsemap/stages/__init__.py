"""The DVC pipeline's stages, each a thin Hydra app over the library (``dvc.yaml`` runs them):

``generate`` -> ``train`` (one per net) -> ``fig5``, ``export`` -> ``evaluate``, ``sitl`` -> ``package``.
Each is ``python -m ellipsemap.stages.<name>`` or ``ellipsemap <name>``.
"""
