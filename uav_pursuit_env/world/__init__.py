"""The world: B episodes of one scenario stepped as arrays, composing the simulation's parts and
the estimation layer's filters (:class:`PursuitWorld`, one control period per ``step``)."""

from .pursuit_world import PursuitWorld, StepInfo

__all__ = ["PursuitWorld", "StepInfo"]
