"""Simulated environments, scripted experts and evaluators. Not built yet."""
