"""Contracts of the translator service, by version (proto/ling/translator/)."""
