"""Overhead crane control laws and nodes."""
