"""Live browser viewer (viser) and the scripted gripper demo."""
