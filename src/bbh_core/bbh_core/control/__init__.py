"""Controllers: plain classes with ``update(state, t) -> drive``; no ROS."""
from .demand import Demand, make_demand
from .pi import PiPositionController

__all__ = ['Demand', 'make_demand', 'PiPositionController']
