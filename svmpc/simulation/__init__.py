"""Closed-loop simulation of controllers on plants, and the study metrics."""
