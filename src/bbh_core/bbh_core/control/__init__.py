"""Controllers: plain classes with ``update(state, t) -> drive``; no ROS."""
from .base import ControlInput, ControlInputBuilder, Controller, control_input_from_estimate
from .demand import Demand, make_demand
from .pi import PiPositionController

__all__ = ['ControlInput', 'ControlInputBuilder', 'Controller', 'control_input_from_estimate',
           'Demand', 'make_demand', 'PiPositionController']
