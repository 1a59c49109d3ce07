"""Composite mass properties of the default vehicle over one wing stroke (SPEC §2 figures).

Run: python examples/mass_properties.py [OUT_DIR]
"""

from _common import out_dir, save

import ornithopter as orn
from ornithopter.report.vehicle_plot import plot_vehicle
from ornithopter.vehicle.analysis import stroke_mass_variation

veh = orn.load_vehicle()
system = orn.MultibodySystem(veh)
var = stroke_mass_variation(veh, system.mass_properties, n_phase=120)
print(f"total mass {sum(b.mass for b in veh.bodies):.3f} kg")
print(f"CoM excursion over the stroke {1e3 * var.com_excursion:.1f} mm (book: 30 mm)")
print(f"largest inertia change {100 * var.max_inertia_change:.1f} % (book: 53.6 %)")
save(plot_vehicle(veh, phase=0.5), out_dir() / "vehicle_bottom_of_stroke.png")
