"""Contracts of the knowledge service, by version (proto/ling/knowledge/)."""
