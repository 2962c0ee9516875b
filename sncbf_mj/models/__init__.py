"""Learned models used by controllers: ego dynamics, the SN-CBF barrier, ensembles, aggregation."""
