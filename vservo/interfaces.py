"""The component protocols, kept under their earlier name: see :mod:`vservo.contracts`."""

from vservo.contracts import Controller, Measurement, Plant, RobotModel, Sensor

__all__ = ["Controller", "Measurement", "Plant", "RobotModel", "Sensor"]
