"""Shared utilities below every layer: paths, atomic files, checkpoints payloads, CLI, GL choice."""
