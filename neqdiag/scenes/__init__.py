"""DEM scenes with known physics, run on a real engine (LIGGGHTS or LAMMPS).

``run_scene('hcs' | 'shear' | 'bed' | 'collision', directory, engine=...)``
writes an input script, runs it and leaves the dumps, the script and a
``scene.json`` metadata file. :mod:`.kinetic` holds the kinetic-theory
predictions the scenes are checked against, :mod:`.validate` the checks.
"""

from .contact import contact_time, hooke_damping, restitution_from_damping, sphere_mass
from .engines import ENGINES, find_engine
from .presets import PRESETS, get_preset
from .runner import SCENE_NAMES, run_scene, write_scene_script
from .setup import (SETUPS, bed_setup, collision_setup, haff_time_enskog, hcs_setup, shear_setup,
                    vortex_critical_length)

__all__ = ["run_scene", "write_scene_script", "SCENE_NAMES", "ENGINES", "find_engine", "PRESETS", "get_preset",
           "SETUPS", "hcs_setup", "shear_setup", "bed_setup", "collision_setup", "haff_time_enskog",
           "vortex_critical_length",
           "hooke_damping", "contact_time", "restitution_from_damping", "sphere_mass"]
