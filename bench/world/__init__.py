"""The world: who is captured and how they move.

``subject`` (a person's true dimensions), ``humanoid`` (their MuJoCo model), ``motions``
(the motion kinds, registered by name), ``bvh`` (real motion capture retargeted onto the
humanoid), ``checks`` (the physical checks of a sequence) and ``sequence`` (a scenario's
ground-truth sequence and its files). Nothing here sees a camera.
"""
