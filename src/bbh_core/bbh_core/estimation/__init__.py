"""State estimation of the hoppers: leg kinematics, contact phases, hop events; no ROS."""
from .attitude import PitchFilter
from .contact import HopEvent, LegPhaseDetector
from .estimator import HopperEstimate, HopperEstimator, estimator_specs, pitch_from_quaternion
from .kinematics import (AccumulatorLegSpring, ArticulatedLegGeometry, ArticulatedLegKinematics,
                         heel_reference_angle_rad, knee_angle_rad)
from .signals import FilteredDerivative, actuator_force_n

__all__ = ['PitchFilter', 'HopEvent', 'LegPhaseDetector', 'HopperEstimate', 'HopperEstimator',
           'estimator_specs', 'pitch_from_quaternion', 'AccumulatorLegSpring',
           'ArticulatedLegGeometry', 'ArticulatedLegKinematics', 'heel_reference_angle_rad',
           'knee_angle_rad', 'FilteredDerivative', 'actuator_force_n']
