"""Obstacle movers behind one interface (`base.ObstacleMover`): the ORCA crowd now."""
