"""Scenarios: MuJoCo worlds with an ego robot, obstacles and a target, behind one contract."""
