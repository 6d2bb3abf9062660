"""Manipulation analysis: session phases, unlatching, robot and human handle trajectories,
compliance, and TSR-constrained replanning."""
