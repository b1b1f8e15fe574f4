"""Contracts of the learner service, by version (proto/ling/learner/)."""
