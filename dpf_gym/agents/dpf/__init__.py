"""Dynamic D-PF (Dynamic Dijkstra-Potential Field), the paper's method, in parts.

1. **Path generation** (reset, :mod:`~dpf_gym.agents.dpf.paths`): the shortest path and up
   to ``paths.n_alternatives`` diverse alternatives on the static map re-inflated by the
   robot radius plus ``margin_cm``, and the *path-net* of connection links between them.
2. **Path selection** (paper eq. 6, :mod:`~dpf_gym.agents.dpf.selection`): each candidate
   costs its length plus the repulsive potential summed along it, from the static blocks
   and the perceived moving bodies; the cheapest is selected.
3. **Execution** (:mod:`~dpf_gym.agents.dpf.tracker`): a potential-field local controller
   attracted by the shared tracker's look-ahead point on the route and repelled by nearby
   blocks and bodies, then the shared velocity safety filter (:mod:`dpf_gym.agents.safety`;
   on by default here and off by default for the paper's A*/Dijkstra baselines;
   ``safety_filter=false`` ablates it).
4. **Switching** (:mod:`~dpf_gym.agents.dpf.switching`): when a perceived body blocks the
   route ahead, eq. 6 is re-evaluated on the rest of the route and on every other candidate
   joined over the path-net or a direct segment, and the robot switches to a cheaper one;
   blocked too long without one, it replans around the perceived bodies.
   ``switching=false`` and ``replan=false`` ablate the two mechanisms.

``nodes_expanded`` counts the cells closed by the two Dijkstra fields and by the replans.
:class:`DynamicDPFAgent` (``dpf``, :mod:`~dpf_gym.agents.dpf.agent`) is the paper's method;
:class:`DynamicDPFPlusAgent` (``dpf_plus``, :mod:`~dpf_gym.agents.dpf.plus`) adds its
departures, each a field of :class:`DPFPlusParams` (docs/tuning_dpf_plus.md).

Defaults (see :class:`DPFParams`) were tuned on ``train``-split seeds (docs/protocol.md, "Seeds"):
with them D-PF reached the goal without collision on train seeds 0-29 of
``dpf_gym/Dynamic600x600-v0`` (mean 879 cm, 111 s, 2.8 switches, 3.6 replans per episode),
train seeds 0-9 of ``dpf_gym/Dynamic300x150-v0`` and 0-11 of ``dpf_gym/Random-v0``, and drove
within 1% of A*'s length on the static map. Reported figures are on the ``test`` split.
"""

from __future__ import annotations

from dpf_gym.agents.dpf.agent import DynamicDPFAgent
from dpf_gym.agents.dpf.params import CandidateParams, DPFParams, LocalParams
from dpf_gym.agents.dpf.plus import DynamicDPFPlusAgent
from dpf_gym.agents.dpf.plus_params import DPFPlusParams, TrafficParams, YieldParams

__all__ = [
    "CandidateParams",
    "DPFParams",
    "DPFPlusParams",
    "DynamicDPFAgent",
    "DynamicDPFPlusAgent",
    "LocalParams",
    "TrafficParams",
    "YieldParams",
]
