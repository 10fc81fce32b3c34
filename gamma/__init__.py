"""gamma: graspability-aware mobile manipulation (GAMMA, ICRA 2024).

The package follows the data flow: ``geometry`` -> ``perception`` (depth, RoI, grasp
detection) -> ``fusion`` (online grasp pose fusion) -> ``encoding`` -> ``rl``, with ``sim``,
``rewards`` and ``eval`` beside it.
"""

__version__ = "0.1.0"
