"""``gpcbench plan``: plan a trajectory, write its directory (CSV, plan.mcap, summary) and figures."""
