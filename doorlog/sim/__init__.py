"""The HSR session simulator: scenes, sessions, rendering, sensor models and ground truth.

``doorlog.sim.simulate.simulate(SimOptions(scenario, ...), cfg, out)`` writes an MCAP log and its
truth tables; see docs/simulator.md.
"""
