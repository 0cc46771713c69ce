"""Build entry for colcon (ament_python); the package is described in setup.cfg."""

from setuptools import setup

setup()
