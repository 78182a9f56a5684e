"""Controller synthesis: families, objectives, optimisation, simulation."""
