"""Contracts of the robot adapters, by version (proto/ling/robot/)."""
