"""Overhead crane plant: model, simulator node, testbed emulator."""
