"""Independent oracles for the multibody engine (test and benchmark code only).

* ``kane``   -- the equations of motion of a Vehicle tree derived with Kane's method in
  ``sympy.physics.mechanics`` (a second, symbolic derivation).
* ``mjcf``   -- the same tree built as a MuJoCo model (a peer library), with the state
  conversions between MuJoCo's coordinates and ours.
* ``trees``  -- small hand-made and seeded random vehicle trees, and random states.
* ``common`` -- the attitude formulas of DESIGN.md written out again, so that the oracles
  do not share code with ``ornithopter.rotations`` or ``ornithopter.multibody``.

Nothing here imports ``ornithopter.multibody``: the oracles only read the plain vehicle
data (``ornithopter.vehicle``).
"""
