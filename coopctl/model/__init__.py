"""The model layer.

Arms (modified DH, URDF), grasps, objects (rigid, articulated, flexible), the
cooperative system and its inverse and direct dynamic models, internal wrenches, static
equilibrium and the range of validity of the models.
"""
