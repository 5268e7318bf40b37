"""Geodesic flows: the fixed-step Runge–Kutta flow that shooting differentiates
(`fixed_step`), and the adaptive diffrax integration behind `exp_map` (`adaptive`)."""

from .adaptive import exp_map as exp_map
