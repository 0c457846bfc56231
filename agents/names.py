"""Names of the shipped agents and of the bench's DQN rows, with nothing loaded.

The command line's parsers read these (``mjnav bench --help``, ``mjnav train --help``),
which must not load torch or the simulator; :mod:`mjnav.agents.registry` and
:mod:`mjnav.agents.dqn` re-export them.
"""

SHIPPED_AGENTS = ("astar", "qlearning", "reactive", "dqn-paper", "dqn", "astar-oracle")
"""Shipped agents, in the order the bench reports them (its default list): the
privileged reference last, below the agents it is a ceiling for."""
DQN_ROWS = ("dqn", "dqn-paper")
"""The bench's DQN rows: ``dqn``, the best DQN mjnav can make under the rules (issue 21),
and ``dqn-paper``, the paper's agent as faithfully as it can be made (12 values,
Table 1, the task's reward)."""
