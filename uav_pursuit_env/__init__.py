"""uav-pursuit-env: cooperative UAV target tracking, after the dissertation
"Graph theoretic framework based cooperative control and estimation of multiple UAVs for
target tracking".

The physics core (``dynamics``, ``maneuvers``, ``sensors``, ``estimation``, ``topology``,
``control``) is plain numpy/scipy and knows nothing of PettingZoo.
"""

__version__ = "0.1.0"
